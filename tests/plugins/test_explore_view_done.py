"""The paper arm's done test with a pixel reward: the distance its task optimizers maximise, in metres at the object
(docs/decisions.md#split.done_on), against viewil's 3-D error."""

from dataclasses import dataclass, replace

import numpy as np
import pytest
from explore_fakes import MAX_M, FakeWorld, run
from viewil_explore.task import reward_distance_m

from view_core.model import Feedback, Plan
from view_core.registry import Registry

CUP = np.array([0.45, 0.05, 0.675])
PX_PER_M = 250.0  # the size of a pixel at the cup: 4 mm, as the campaigns' camera 1 m away
FAST = {"n_regions": 30, "n_samples": 1500}


@dataclass
class DepthBlindWorld(FakeWorld):
    """A camera looking straight down: its pixel reward sees the cup's x-y error only, the 3-D error its height too.

    with_scale: the rollout carries the camera observer's metres per pixel (``object_m_per_px``), as a camera's does.
    """

    with_scale: bool = True

    def feedback(self, plan: Plan) -> Feedback:
        fb = super().feedback(plan)
        miss = fb.rollout.object_positions_m - self.obj_track_m[plan.index]
        xy_m = np.minimum(np.linalg.norm(miss[:, :2], axis=1), MAX_M)
        scale = np.full(len(plan), 1.0 / PX_PER_M) if self.with_scale else None
        return replace(fb, rewards=-xy_m * PX_PER_M, rollout=replace(fb.rollout, object_m_per_px=scale))


def lifted_too_high(with_scale: bool = True):
    """Pick with an exact prior but its lift row 5 cm too high: the camera's pixel is right, the height is not."""
    world = DepthBlindWorld(task="pick", cup_m=CUP, px_per_m=PX_PER_M, with_scale=with_scale)
    problem = world.problem(noise_m=0.0, object_noise_m=0.0, rng=np.random.default_rng(0))
    pos = problem.subtask.prior.hand.positions_m.copy()
    pos[2, 2] += 0.05
    sub = replace(problem.subtask, prior=problem.subtask.prior.with_hand_positions(pos))
    return world, replace(problem, subtask=sub)


@pytest.mark.parametrize("explorer", ["view", "ours-bo"])
def test_the_papers_arm_is_done_when_its_pixel_reward_is_within_the_tolerance_at_the_object(explorer):
    world, problem = lifted_too_high()
    fb = world.feedback(
        Plan(positions_m=problem.subtask.prior.hand.positions_m, gripper=world.gripper, index=np.arange(3))
    )
    assert fb.object_error_m[2] == pytest.approx(0.05) and fb.rewards[2] == 0.0  # blind to the height
    reg = Registry()
    ex = reg.create("explorers", explorer, problem, registry=reg, seed=0, **(FAST if explorer == "view" else {}))
    out = run(ex, world, budget=5)
    assert ex.done and out["asks"] == 1  # the prior's replay held and matched every pixel: Algorithm 4 stops


@pytest.mark.parametrize("params", [{"task_objective": "error"}, {"done_on": "error"}])
def test_the_3d_error_done_test_is_viewils_and_a_switch_of_the_papers_arm(params):
    world, problem = lifted_too_high()
    reg = Registry()
    ex = reg.create("explorers", "view", problem, registry=reg, seed=0, **params, **FAST)
    run(ex, world, budget=1)
    assert not ex.done  # 5 cm of height error is over freeze_m, whatever the pixels say


def test_viewil_keeps_the_3d_error_as_its_done_test():
    world, problem = lifted_too_high()
    reg = Registry()
    vil = reg.create("explorers", "viewil", problem, registry=reg, seed=0, **FAST)
    run(vil, world, budget=1)
    assert not vil.done


def test_without_the_cameras_scale_the_done_test_is_the_3d_error():
    world, problem = lifted_too_high(with_scale=False)
    reg = Registry()
    ex = reg.create("explorers", "view", problem, registry=reg, seed=0, **FAST)
    run(ex, world, budget=1)
    assert not ex.done


def test_reward_distance_is_the_pixel_distance_times_the_pixel_size_of_this_subtasks_rows():
    world, problem = lifted_too_high()
    plan = Plan(
        positions_m=problem.subtask.prior.hand.positions_m + [0.02, 0.0, 0.0], gripper=world.gripper, index=np.arange(3)
    )
    fb = world.feedback(plan)
    np.testing.assert_allclose(reward_distance_m(fb), -fb.rewards / PX_PER_M)
    # a rollout of the whole plan (an earlier subtask's 2 rows first): this subtask's rows are its last ones
    scale = np.r_[9.0, 9.0, np.full(3, 1.0 / PX_PER_M)]
    longer = replace(
        fb.rollout,
        object_m_per_px=scale,
        ee_positions_m=np.vstack([np.zeros((2, 3)), fb.rollout.ee_positions_m]),
        object_positions_m=np.vstack([np.zeros((2, 3)), fb.rollout.object_positions_m]),
        holding=np.r_[False, False, fb.rollout.holding],
    )
    np.testing.assert_allclose(reward_distance_m(replace(fb, rollout=longer)), -fb.rewards / PX_PER_M)
    assert reward_distance_m(replace(fb, rollout=replace(fb.rollout, object_m_per_px=None))) is None
