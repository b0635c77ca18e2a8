import gc
from dataclasses import asdict

import numpy as np
import pytest
from fake_world import FakeWorld
from plugin_fakes import registry_with

from view_core.config import LearnConfig
from view_core.errors import ConfigError, PluginContractError, ShapeError
from view_core.interfaces import Explorer
from view_core.learn import DemoCache, RolloutRecord, TrialResult, observed, run_trial
from view_core.model import Plan


class Stubborn(Explorer):
    """Replays the prior forever and never declares success: exercises the budget."""

    def __init__(self, problem, *, registry, seed):
        super().__init__(problem, registry=registry, seed=seed)
        self.sub = problem.subtask

    def _ask(self):
        h = self.sub.prior.hand
        return Plan(positions_m=h.positions_m, gripper=h.gripper, index=np.arange(len(h)))

    def _tell(self, feedback):
        pass

    @property
    def done(self):
        return False

    @property
    def phase(self):
        return "grasp"

    @property
    def solution(self):
        return None


def test_prior_replay_without_noise_solves_in_one_rollout():
    world = FakeWorld()
    cfg = LearnConfig(task="pick", explorer="prior", noise_model="none", object_noise_std_m=0.0)
    res = run_trial(cfg, 3, robot=world)
    assert res.success and res.rollouts == 1 and res.grasp_rollouts == 1 and res.task_rollouts == 0
    assert res.waypoints == 3
    assert world.executed == 1


def test_the_camera_bias_shifts_observed_object_positions_only():
    world = FakeWorld()
    world.connect()
    plan = Plan(positions_m=[[0.4, 0.0, 0.3], [0.5, 0.0, 0.1]], gripper=[0, 1], index=[0, 1])
    world.reset(seed=0, scene=world.sample_scene("pick", np.random.default_rng(0)))
    raw = world.execute(plan)
    b = np.array([0.01, -0.02, 0.005])
    seen = observed(raw, b)
    assert np.allclose(seen.object_positions_m, raw.object_positions_m + b)
    assert np.allclose(seen.object_start_m, raw.object_start_m + b)
    assert np.allclose(seen.object_final_m, raw.object_final_m + b)
    assert np.array_equal(seen.ee_positions_m, raw.ee_positions_m) and np.array_equal(seen.holding, raw.holding)
    same_pixels = raw.object_pixels is None or np.array_equal(seen.object_pixels, raw.object_pixels)
    assert same_pixels and seen.object_upright == raw.object_upright


def test_rewards_cancel_the_camera_bias_that_the_object_estimate_carries():
    # the prior replay visits the same plan whatever the object noise; rewards in metres compare the demonstration's
    # track with the rollout's observations, which carry the same bias, so they do not change with it
    def rewards(object_noise):
        cfg = LearnConfig(
            task="move", explorer="prior", noise_model="none", object_noise_std_m=object_noise, reward_unit="m"
        )
        res = run_trial(cfg, 5, robot=FakeWorld())
        return np.array(res.log[0].rewards), res

    clean, a = rewards(0.0)
    biased, b = rewards(0.05)
    assert np.allclose(clean, biased, atol=1e-9) and a.physics_reason == b.physics_reason


class CountingWorld(FakeWorld):
    def __init__(self):
        super().__init__()
        self.demos = 0

    def demonstrate(self, task, scene, rng):
        self.demos += 1
        return super().demonstrate(task, scene, rng)


def test_a_demo_cache_records_each_demonstration_once_and_results_do_not_change():
    world, demos, reg = CountingWorld(), DemoCache(), registry_with("explorers", stubborn=Stubborn)
    cfgs = [
        LearnConfig(task="move", noise_std_m=s, explorer=e, budget=20)
        for s in (0.05, 0.1)
        for e in ("view", "stubborn")
    ]
    cached = [run_trial(c, 4, robot=world, demos=demos, registry=reg) for c in cfgs]
    assert world.demos == 1 and demos.hits == 3 and len(demos) == 1  # four variants of one (task, seed): one recording
    bare = CountingWorld()
    uncached = [run_trial(c, 4, robot=bare, registry=reg) for c in cfgs]  # no cache: each trial records its own
    assert bare.demos == 4
    fresh = [run_trial(c, 4, robot=FakeWorld(), registry=reg) for c in cfgs]
    for a, b, c in zip(cached, uncached, fresh, strict=True):
        assert a.to_dict() | {"wall_s": 0, "log": None} == b.to_dict() | {"wall_s": 0, "log": None}
        assert a.to_dict() | {"wall_s": 0, "log": None} == c.to_dict() | {"wall_s": 0, "log": None}
        strip = [[{k: v for k, v in asdict(r).items() if k != "wall_s"} for r in t.log] for t in (a, b, c)]
        assert strip[0] == strip[1] == strip[2]
    run_trial(cfgs[0], 5, robot=world, demos=demos)
    run_trial(LearnConfig(task="pick"), 4, robot=world, demos=demos)
    assert world.demos == 3  # another seed, another task: recorded
    other = CountingWorld()
    run_trial(cfgs[0], 4, robot=other, demos=demos)
    assert other.demos == 1  # one cache, two robots: each robot records its own


def test_a_demo_cache_keeps_its_latest_entries_and_forgets_a_dropped_robot():
    world, demos, reg = CountingWorld(), DemoCache(size=2), registry_with("explorers", stubborn=Stubborn)
    cfg = LearnConfig(task="pick", explorer="stubborn", budget=1)
    for seed in (1, 2, 3, 1):
        run_trial(cfg, seed, robot=world, demos=demos, registry=reg)
    assert world.demos == 4 and len(demos) == 2  # seed 1 was evicted by seed 3, so recorded again
    run_trial(cfg, 3, robot=world, demos=demos, registry=reg)
    assert world.demos == 4
    del world
    gc.collect()
    assert len(demos) == 0
    with pytest.raises(ConfigError, match="DemoCache.size"):
        DemoCache(size=0)


@pytest.mark.parametrize("task", ["pick", "push", "move"])
def test_view_learns_each_task_in_the_fake_world(task):
    cfg = LearnConfig(task=task, noise_std_m=0.05)
    res = run_trial(cfg, 11, robot=FakeWorld())
    assert res.success, res.summary()
    assert res.rollouts == res.grasp_rollouts + res.task_rollouts == len(res.log)
    assert res.rollouts <= 100
    assert [r.index for r in res.log] == list(range(res.rollouts))


class Wandering(Stubborn):
    """Says it explores something that is neither the grasp nor the task."""

    @property
    def phase(self):
        return "elsewhere"


def test_an_explorer_phase_outside_grasp_and_task_is_a_contract_error():
    cfg = LearnConfig(task="pick", explorer="wandering", budget=3)
    with pytest.raises(PluginContractError, match="explorer 'wandering'.phase: expected one of grasp, task"):
        run_trial(cfg, 0, robot=FakeWorld(), registry=registry_with("explorers", wandering=Wandering))


def test_rollout_records_are_typed_and_results_round_trip_through_dicts():
    res = run_trial(
        LearnConfig(task="pick", explorer="stubborn", budget=2),
        0,
        robot=FakeWorld(),
        registry=registry_with("explorers", stubborn=Stubborn),
    )
    assert [r.phase for r in res.log] == ["grasp", "grasp"]
    again = TrialResult.from_dict(res.to_dict())
    assert again == res and all(isinstance(r, RolloutRecord) for r in again.log)
    with pytest.raises(ShapeError, match="RolloutRecord.phase: expected one of grasp, task, got 'home'"):
        RolloutRecord(**(res.to_dict()["log"][0] | {"phase": "home"}))
    with pytest.raises(ShapeError, match="trial result lacks rollouts, grasp_rollouts.* and has unknown fields extra"):
        TrialResult.from_dict({"task": "pick", "seed": 0, "success": True, "extra": 1})
    with pytest.raises(ShapeError, match=r"log\[1\] lacks score"):
        data = res.to_dict()
        del data["log"][1]["score"]
        TrialResult.from_dict(data)


def test_budget_counts_every_rollout():
    world = FakeWorld()
    cfg = LearnConfig(task="pick", explorer="stubborn", budget=7)
    res = run_trial(cfg, 0, robot=world, registry=registry_with("explorers", stubborn=Stubborn))
    assert not res.success and not res.explorer_done
    assert res.rollouts == 7 == world.executed
    assert res.solution_waypoints_m is None


def test_same_seed_same_result_and_fair_priors():
    a = run_trial(LearnConfig(task="move", noise_std_m=0.1), 5, robot=FakeWorld())
    b = run_trial(LearnConfig(task="move", noise_std_m=0.1), 5, robot=FakeWorld())
    assert a.to_dict() | {"wall_s": 0, "log": None} == b.to_dict() | {"wall_s": 0, "log": None}
    assert [r.rewards for r in a.log] == [r.rewards for r in b.log]
    # a different explorer with the same seed sees exactly the same distorted prior
    c = run_trial(LearnConfig(task="move", noise_std_m=0.1, explorer="prior"), 5, robot=FakeWorld())
    assert c.prior_waypoints_m == a.prior_waypoints_m
    d = run_trial(LearnConfig(task="move", noise_std_m=0.1), 6, robot=FakeWorld())
    assert d.prior_waypoints_m != a.prior_waypoints_m


def test_long_demonstration_is_learned_as_subtasks():
    world = FakeWorld(chain=True)
    res = run_trial(LearnConfig(task="move", noise_model="none", object_noise_std_m=0.0), 2, robot=world)
    assert res.success, res.summary()
    assert {r.subtask for r in res.log} == {0, 1}
    # the 7 keyframes plus the last contact frame during the retreat (contact lasts until the fingers leave the cup)
    assert res.waypoints == 8


def test_progress_callback_sees_every_rollout():
    seen = []
    res = run_trial(LearnConfig(task="pick", noise_std_m=0.05), 1, robot=FakeWorld(), on_rollout=seen.append)
    assert len(seen) == res.rollouts
    assert seen[-1].physics_success == res.physics_success


def test_residual_needs_a_path():
    cfg = LearnConfig(task="pick", residual="mlp")
    with pytest.raises(ConfigError, match="residual_path"):
        run_trial(cfg, 0, robot=FakeWorld())


def test_a_missing_model_file_fails_before_the_robot_is_touched(tmp_path):
    world = FakeWorld()
    cfg = LearnConfig(task="pick", residual="mlp", residual_path=str(tmp_path / "absent.pt"))
    with pytest.raises(FileNotFoundError, match="absent.pt"):
        run_trial(cfg, 0, robot=world)
    assert not world._connected and world.executed == 0


def test_config_rejects_unknown_keys_and_bad_values():
    with pytest.raises(ValueError, match="budgett"):
        LearnConfig(task="pick", budgett=3)
    with pytest.raises(ValueError, match="noise_std_m"):
        LearnConfig(task="pick", noise_std_m=-0.1)
    assert LearnConfig(task="pick").digest() == LearnConfig(task="pick").digest()
    assert LearnConfig(task="pick").digest() != LearnConfig(task="push").digest()
