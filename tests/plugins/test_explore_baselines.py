import numpy as np
import pytest
from explore_fakes import WORKSPACE, FakeWorld, RecordingRegistry, ScriptedOptimizer, raised_at_the_end, run
from viewil_explore.baselines import PriorReplay, UnifiedBO
from viewil_explore.regions import grasp_box

from view_core.errors import AskTellOrderError
from view_core.model import Box
from view_core.registry import Registry

CUP = np.array([0.45, 0.05, 0.675])
GOAL = np.array([0.45, 0.25, 0.675])


def setup(task="move", noise=0.1, object_noise=0.01):
    world = FakeWorld(task=task, cup_m=CUP, goal_m=GOAL)
    return world, world.problem(noise_m=noise, object_noise_m=object_noise, rng=np.random.default_rng(0))


def test_prior_replay_is_one_rollout_of_the_prior():
    world, problem = setup()
    reg = Registry()
    ex = reg.create("explorers", "prior", problem, registry=reg, seed=0)
    assert isinstance(ex, PriorReplay) and ex.phase == "grasp" and ex.solution is None
    with pytest.raises(AskTellOrderError, match="without calling ask"):
        ex.tell(world.feedback(PriorReplay(problem, registry=reg, seed=0).ask()))
    plan = ex.ask()
    assert np.array_equal(plan.positions_m, WORKSPACE.clip(problem.subtask.prior.hand.positions_m))
    with pytest.raises(AskTellOrderError, match="twice"):
        ex.ask()
    ex.tell(world.feedback(plan))
    assert ex.done and ex.solution is plan and ex.rollouts == 1
    with pytest.raises(AskTellOrderError, match="solved"):
        ex.ask()


class Recorder(ScriptedOptimizer):
    """Records the bounds and x0 it was built with; steps 1 cm along the first coordinate."""

    def __init__(self, bounds, *, seed, x0=None):
        super().__init__(bounds, seed=seed, x0=x0, steps=[np.eye(bounds.dim)[0] * 0.01])


@pytest.mark.parametrize("objective", ["error", "reward"])
def test_unified_bo_searches_every_row_after_the_start_at_once(objective):
    world = FakeWorld(task="move", cup_m=CUP, goal_m=GOAL, px_per_m=450.0)  # rewards != minus errors
    problem = world.problem(noise_m=0.1, object_noise_m=0.01, rng=np.random.default_rng(0))
    reg = RecordingRegistry({("optimizers", "rec"): Recorder})
    ex = reg.create(
        "explorers", "unified-bo", problem, registry=reg, seed=0, optimizer="rec", delta_m=0.2, objective=objective
    )
    assert isinstance(ex, UnifiedBO) and ex.phase == "task"
    (_, _, (bounds,), kwargs, opt) = reg.made("optimizers")[0]
    prior = WORKSPACE.clip(problem.subtask.prior.hand.positions_m)
    assert bounds.dim == 3 * (4 - 1)
    g = problem.subtask.grasp_index
    for r in range(1, 4):
        want = Box(lower=prior[r] - 0.2, upper=prior[r] + 0.2).intersect(WORKSPACE)
        if r == g:  # the grasp row searches VIEW's box B, like the reference code's unified BO
            want = grasp_box(
                problem.subtask.prior.hand.positions_m[g],
                problem.subtask.object_grasp_m,
                delta_m=0.05,
                object_margin_m=0.0,  # the paper's B: no cube around the object estimate by default
                workspace=WORKSPACE,
            )
        assert np.allclose(bounds.lower[3 * (r - 1) : 3 * r], want.lower)
        assert np.allclose(bounds.upper[3 * (r - 1) : 3 * r], want.upper)
    assert np.allclose(kwargs["x0"], prior[1:].reshape(-1))
    plan = ex.ask()
    assert np.array_equal(plan.positions_m, prior)  # x0 first: the prior itself
    fb = world.feedback(plan)
    ex.tell(fb)
    values = fb.rewards if objective == "reward" else -fb.object_error_m
    assert opt.told[0][1] == pytest.approx(float(np.sum(values[1:])))  # the sum over the rows after the start
    plan2 = ex.ask()
    assert np.allclose(plan2.positions_m[1], prior[1] + [0.01, 0, 0]) and np.array_equal(plan2.positions_m[0], prior[0])


def test_unified_bo_is_done_only_when_holding_and_every_task_row_is_close():
    world, problem = setup(noise=0.0, object_noise=0.0)
    reg = Registry()
    ex = reg.create("explorers", "unified-bo", problem, registry=reg, seed=0)
    assert run(ex, world)["asks"] == 1 and ex.done  # an exact prior: done in its first rollout
    world, problem = setup(noise=0.1)
    ex = reg.create("explorers", "unified-bo", problem, registry=reg, seed=0, optimizer="random")
    out = run(ex, world, budget=15)
    for plan in out["plans"][:-1] if ex.done else out["plans"]:
        fb = world.feedback(plan)
        assert not (fb.holding[2] and np.all(fb.object_error_m[2:] < ex.params.freeze_m))


@pytest.mark.parametrize("rest_m", [0.0, 0.015])
def test_unified_bo_stops_on_the_split_explorers_rest_test(rest_m):
    # an exact move prior whose placed cup is reported 2 cm above the demonstration's (3-D error 2.04 cm): done on
    # freeze_m alone, not with the rest test the split explorers share (docs/decisions.md#split.rest_m)
    world, problem = setup(noise=0.0, object_noise=0.0)
    reg = Registry()
    ex = reg.create("explorers", "unified-bo", problem, registry=reg, seed=0, rest_m=rest_m)
    ex.tell(raised_at_the_end(world, ex.ask(), 0.02))
    assert ex.done is (rest_m == 0.0)


def test_ours_bo_grasp_starts_at_the_object_grasp_estimate_with_object_first():
    world, problem = setup()
    reg = RecordingRegistry({("optimizers", "rec"): Recorder})
    # object_first is one of viewil's departures (the paper's default, off, is the next test)
    ex = reg.create("explorers", "ours-bo", problem, registry=reg, seed=0, grasp_optimizer="rec", object_first=True)
    first = ex.ask()
    ex.tell(world.feedback(first))
    plan = ex.ask()
    (made,) = reg.made("optimizers", "rec")
    *_, kwargs, opt = made
    probe = ex.box.clip(problem.subtask.object_grasp_m)
    assert np.array_equal(kwargs["x0"], probe) and np.array_equal(ex.first_probe, probe)
    # nothing was told yet: the optimizer only knows points it asked, and the probe is its first
    assert opt.told == [] and np.allclose(plan.positions_m[1], probe)
    assert not np.allclose(probe, first.positions_m[1])


def test_ours_bo_grasp_is_one_optimizer_over_the_box_from_the_prior_grasp():
    world, problem = setup()
    reg = RecordingRegistry({("optimizers", "rec"): Recorder})
    ex = reg.create("explorers", "ours-bo", problem, registry=reg, seed=0, grasp_optimizer="rec")
    assert ex.first_probe is None  # the paper's default: no object-first probe
    first = ex.ask()
    fb = world.feedback(first)
    ex.tell(fb)
    plan = ex.ask()
    (made,) = reg.made("optimizers", "rec")
    _, _, (bounds,), kwargs, opt = made
    assert np.array_equal(bounds.lower, ex.box.lower) and np.array_equal(bounds.upper, ex.box.upper)
    assert np.array_equal(kwargs["x0"], first.positions_m[1])
    # the prior's grasp point was told its known reward R_0; the second rollout already tries a new point
    assert len(opt.told) == 1 and opt.told[0][1] == fb.rewards[2]
    assert np.allclose(plan.positions_m[1], ex.box.clip(first.positions_m[1] + [0.01, 0, 0]))
    assert ex.grasp_search is not None and not hasattr(ex, "centroids")
