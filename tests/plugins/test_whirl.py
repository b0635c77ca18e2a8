"""The WHIRL baseline explorer: order checks, determinism, batch/elite mechanics, the exploration VAE, clipping, and
learning on an analytic fake world (no simulator)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from explore_fakes import FakeWorld as SplitFakeWorld
from explore_fakes import raised_at_the_end
from viewil_whirl.vae import CorrectionVAE
from viewil_whirl.whirl import WhirlExplorer

from view_core.errors import AskTellOrderError, ConfigError, ShapeError
from view_core.interfaces import ExplorationProblem
from view_core.model import Box, Feedback, ObjectTrack, Plan, Prior, RolloutResult, Subtask, Trajectory
from view_core.registry import Registry

WORKSPACE = Box(lower=np.array([0.1, -0.5, 0.63]), upper=np.array([0.8, 0.5, 1.4]))
HOME_M = np.array([0.31, 0.0, 1.11])
#: the grasp holds when the grasp row is this close to the hidden grasp point (metres)
GRASP_RADIUS_M = 0.05
#: the reward's distance bound, as view_core.reward bounds it (metres)
MAX_M = 0.5
#: the mechanics tests do not need a well-trained VAE; a few steps keep them fast
FAST = {"epochs": 3}


class FakeWorld:
    """Hidden true waypoints; the grasp (row g = 1) holds only within GRASP_RADIUS_M of the hidden grasp point.

    Once held, the object is where the hand is, so a later row's object error is the row's distance to its hidden
    true waypoint; a missed grasp leaves the object where it stood. Rewards are minus the error (metres, bounded).
    task "pick": home, grasp, lift (d = 6); "move": home, grasp, lift, place (d = 9).
    """

    g = 1

    def __init__(self, task: str, *, noise_m: float, seed: int) -> None:
        rng = np.random.default_rng(seed)
        cup = np.array([rng.uniform(0.35, 0.6), rng.uniform(-0.25, 0.25), 0.68])
        rows = [HOME_M, cup, cup + np.array([0.0, 0.0, 0.15])]
        if task == "move":
            rows.append(cup + np.array([0.05, 0.15, 0.10]))
        self.true_m = np.stack(rows)
        n = len(rows)
        self.gripper = np.array([0.0] + [1.0] * (n - 1))
        # the demonstration's object track: standing at the grasp point until grasped, then carried
        self.demo_m = self.true_m[np.maximum(np.arange(n), self.g)]
        hand = self.true_m.copy()
        hand[1:] += rng.normal(0.0, noise_m, size=(n - 1, 3))
        self.prior_m = hand

    def problem(self, workspace: Box = WORKSPACE) -> ExplorationProblem:
        n = self.true_m.shape[0]
        t = np.arange(n, dtype=float)
        prior = Prior(
            hand=Trajectory(times_s=t, positions_m=self.prior_m, contact=t >= self.g, gripper=self.gripper),
            obj=ObjectTrack(tag="cup", times_s=t, positions_m=self.demo_m),
        )
        return ExplorationProblem(
            subtask=Subtask(prior=prior, grasp_index=self.g), workspace=workspace, reward_unit="m"
        )

    def feedback(self, plan: Plan) -> Feedback:
        p = plan.positions_m
        held = bool(np.linalg.norm(p[self.g] - self.true_m[self.g]) < GRASP_RADIUS_M)
        obj = self.demo_m.copy()
        obj[self.g + 1 :] = p[self.g + 1 :] if held else self.true_m[self.g]
        err = np.minimum(np.linalg.norm(obj - self.demo_m, axis=1), MAX_M)
        holding = (np.arange(len(p)) >= self.g) & held
        return _feedback(plan, -err, err, holding, obj)

    def solved(self, plan: Plan, freeze_m: float) -> bool:
        """The world's own judgement (hidden truth): grasped and every later row within freeze_m of the truth."""
        p = plan.positions_m
        held = np.linalg.norm(p[self.g] - self.true_m[self.g]) < GRASP_RADIUS_M
        return bool(held and np.all(np.linalg.norm(p[self.g + 1 :] - self.true_m[self.g + 1 :], axis=1) < freeze_m))


def _feedback(plan: Plan, rewards, err, holding, obj=None, *, lost: bool = False) -> Feedback:
    m = len(plan)
    obj = np.zeros((m, 3)) if obj is None else obj
    rollout = RolloutResult(
        ee_positions_m=plan.positions_m,
        object_positions_m=obj,
        holding=holding,
        object_start_m=obj[0],
        object_final_m=obj[-1],
        object_upright=True,
        object_lost=lost,
    )
    return Feedback(plan=plan, rewards=rewards, object_error_m=err, holding=holding, object_lost=lost, rollout=rollout)


def binomial_p_value(k: int, n: int, p: float) -> float:
    """Exact two-sided binomial test: the probability of an outcome no likelier than k (scipy's definition)."""
    pmf = np.array([math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(n + 1)])
    return float(min(1.0, pmf[pmf <= pmf[k] * (1 + 1e-7)].sum()))


def whirl(world: FakeWorld, seed=0, **params) -> WhirlExplorer:
    return WhirlExplorer(world.problem(), registry=Registry(), seed=seed, **params)


def drive(explorer: WhirlExplorer, respond, rollouts: int) -> list[Plan]:
    plans = []
    for _ in range(rollouts):
        if explorer.done:
            break
        plan = explorer.ask()
        plans.append(plan)
        explorer.tell(respond(plan))
    return plans


# the plugin and its contract ----------------------------------------------------------------------------------------
def test_registered_as_whirl_and_constructed_by_the_registry():
    registry = Registry()
    assert registry.load("explorers", "whirl") is WhirlExplorer
    world = FakeWorld("move", noise_m=0.04, seed=0)
    ex = registry.create("explorers", "whirl", world.problem(), registry=registry, seed=3, batch_size=5, elite_count=2)
    assert isinstance(ex, WhirlExplorer)
    assert (ex.done, ex.phase, ex.solution, ex.dim) == (False, "task", None, 9)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("batch_size", 0),
        ("elite_count", 31),  # more elites than the batch of 30
        ("explore_prob", 1.5),
        ("latent_dim", 0),
        ("kl_weight", -1.0),
        ("epochs", 0),
        ("lr", 0.0),
        ("init_std_m", 0.0),
        ("min_std_m", -0.01),
        ("freeze_m", float("nan")),
        ("hidden", 2.5),
    ],
)
def test_rejects_bad_parameters_naming_them(field, value):
    with pytest.raises(ConfigError, match=field) as info:
        whirl(FakeWorld("pick", noise_m=0.04, seed=0), **{field: value})
    assert info.value.key == field


def test_rejects_a_bad_seed_and_problem():
    world = FakeWorld("pick", noise_m=0.04, seed=0)
    with pytest.raises(ConfigError, match="seed"):
        whirl(world, seed=-1)
    with pytest.raises(ConfigError, match="problem"):
        WhirlExplorer(world, registry=Registry(), seed=0)


def test_ask_tell_order_is_enforced():
    world = FakeWorld("move", noise_m=0.04, seed=0)
    ex = whirl(world, batch_size=4, elite_count=2, **FAST)
    with pytest.raises(AskTellOrderError, match="without calling ask"):
        ex.tell(world.feedback(Plan(positions_m=world.prior_m, gripper=world.gripper, index=np.arange(4))))
    plan = ex.ask()
    with pytest.raises(AskTellOrderError, match="twice"):
        ex.ask()
    other = Plan(positions_m=plan.positions_m + 0.01, gripper=plan.gripper, index=plan.index)
    with pytest.raises(AskTellOrderError, match="other than"):
        ex.tell(world.feedback(other))
    with pytest.raises(ShapeError, match="Feedback"):
        ex.tell(plan)
    ex.tell(world.feedback(plan))  # the refused tells left the pending ask in place
    assert ex.rollouts == 1
    with pytest.raises(AskTellOrderError, match="without calling ask"):
        ex.tell(world.feedback(plan))


def test_first_ask_is_the_prior_and_a_solved_prior_is_done_at_once():
    world = FakeWorld("move", noise_m=0.0, seed=1)  # the prior is the truth: its replay solves the task
    ex = whirl(world)
    plan = ex.ask()
    np.testing.assert_array_equal(plan.positions_m, WORKSPACE.clip(world.prior_m))
    np.testing.assert_array_equal(plan.gripper, world.gripper)
    np.testing.assert_array_equal(plan.index, np.arange(4))
    ex.tell(world.feedback(plan))
    assert ex.done and ex.solution is plan and ex.sources == ("prior",)
    np.testing.assert_array_equal(ex.corrections_m, np.zeros((1, 9)))
    with pytest.raises(AskTellOrderError, match="solved"):
        ex.ask()


def test_done_needs_the_object_held_at_g_plus_1_and_every_later_row_under_freeze():
    world = FakeWorld("move", noise_m=0.04, seed=0)
    held = np.array([False, True, True, True])
    ok = np.array([0.03, 0.0, 0.024, 0.024])  # row 0 is before the grasp: its error is the estimate's, not judged
    cases = [
        (held, ok, False, True),
        (np.zeros(4, dtype=bool), ok, False, False),  # not held
        (held, ok, True, False),  # held but the object was lost
        (held, np.array([0.0, 0.0, 0.024, 0.026]), False, False),  # the last row is off (freeze_m 0.025)
    ]
    for holding, err, lost, done in cases:
        ex = whirl(world, **FAST)
        plan = ex.ask()
        ex.tell(_feedback(plan, -err, err, holding, lost=lost))
        assert ex.done is done, (holding, err, lost)
        assert (ex.solution is plan) is done


@pytest.mark.parametrize("rest_m", [0.0, 0.015])
def test_done_holds_a_resting_object_to_the_split_explorers_rest_test(rest_m):
    # an exact move prior (the first plan is the prior itself) whose placed cup is reported 2 cm above the
    # demonstration's, 2.04 cm in 3-D: done on freeze_m alone, not with rest_m (docs/decisions.md#split.rest_m)
    cup = np.array([0.45, 0.05, 0.675])
    world = SplitFakeWorld(task="move", cup_m=cup, goal_m=cup + [0.0, 0.2, 0.0])
    problem = world.problem(noise_m=0.0, object_noise_m=0.0, rng=np.random.default_rng(0))
    ex = WhirlExplorer(problem, registry=Registry(), seed=0, **FAST, rest_m=rest_m)
    ex.tell(raised_at_the_end(world, ex.ask(), 0.02))
    assert ex.done is (rest_m == 0.0)


# determinism and randomness -----------------------------------------------------------------------------------------
def test_same_seed_gives_the_same_plans_bit_for_bit_and_leaves_global_state_alone():
    world = FakeWorld("move", noise_m=0.04, seed=2)
    # the legacy global state is read on purpose: the explorer must leave it alone
    torch_state, np_state = torch.random.get_rng_state(), np.random.get_state()[1].copy()  # noqa: NPY002
    seq = np.random.SeedSequence(11)
    kw = {"batch_size": 6, "elite_count": 3, "epochs": 10}
    runs = [drive(whirl(world, seed=s, **kw), world.feedback, 16) for s in (seq, seq, 12)]
    assert seq.n_children_spawned == 0  # a passed SeedSequence is copied, not consumed
    a, b, c = ([p.positions_m for p in r] for r in runs)
    assert len(a) == len(b) == 16  # two refits and a third batch
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a[1:], c[1:], strict=True))
    assert torch.equal(torch.random.get_rng_state(), torch_state)
    assert np.array_equal(np.random.get_state()[1], np_state)  # noqa: NPY002


def test_the_initial_task_vae_samples_the_stated_spread_around_zero():
    gen = torch.Generator().manual_seed(0)
    vae = CorrectionVAE.prior(9, std_m=0.07, latent_dim=4, hidden=32, generator=gen)
    x = vae.sample(20000, generator=gen)
    # 20000 draws: the mean's standard error is 0.07 / 141 = 5e-4 m, the std's 0.07 / 200 = 3.5e-4 m; 6 sigma bounds
    np.testing.assert_allclose(x.mean(axis=0), 0.0, atol=3e-3)
    np.testing.assert_allclose(x.std(axis=0), 0.07, atol=2.1e-3)


# one WHIRL iteration ------------------------------------------------------------------------------------------------
class GradedWorld:
    """Rewards from the grasp row's x-correction c0 (no physics): c0 > 0 improves every row by 0.5 c0 (best return),
    c0 < 0 worsens every row by 2 |c0| (the biggest change from the prior's replay). So the task elites lie at
    c0 > 0 and the scene-changing rollouts at c0 < 0."""

    def __init__(self, prior_m: np.ndarray) -> None:
        self.prior_m = prior_m

    def __call__(self, plan: Plan) -> Feedback:
        c0 = float(plan.positions_m[1, 0] - self.prior_m[1, 0])
        r = np.full(len(plan), -0.2) + (0.5 * c0 if c0 > 0 else 2.0 * c0)
        return _feedback(plan, r, -r, np.zeros(len(plan), dtype=bool))


def test_refit_happens_after_batch_size_tells_on_the_batch_elites():
    world = FakeWorld("move", noise_m=0.04, seed=0)
    ex = whirl(world, batch_size=8, elite_count=3, **FAST)
    respond = GradedWorld(WORKSPACE.clip(world.prior_m))
    drive(ex, respond, 7)
    assert ex.refits == 0 and ex.elite_rows.size == 0
    drive(ex, respond, 1)
    assert ex.refits == 1
    returns, changes = ex.returns, ex.changes
    assert np.unique(returns).size == 8  # distinct, so the top three are well defined
    assert set(ex.elite_rows) == set(np.argsort(-returns)[:3])
    assert set(ex.explore_rows) == set(np.argsort(-changes)[:3])
    # each VAE was fitted on its rows: their standardisation is those corrections' mean
    np.testing.assert_allclose(ex.task_vae.centre_m, ex.corrections_m[ex.elite_rows].mean(axis=0))
    np.testing.assert_allclose(ex.explore_vae.centre_m, ex.corrections_m[ex.explore_rows].mean(axis=0))
    drive(ex, respond, 7)
    assert ex.refits == 1  # the second batch is one short of done
    drive(ex, respond, 1)
    assert ex.refits == 2
    returns, second = ex.returns, np.arange(8, 16)
    assert set(ex.elite_rows) == set(second[np.argsort(-returns[second])[:3]])  # elites come from this batch only


def test_explore_draws_come_from_the_exploration_vae():
    world = FakeWorld("move", noise_m=0.04, seed=0)
    ex = whirl(world, batch_size=40, elite_count=8, explore_prob=0.5, init_std_m=0.05)
    respond = GradedWorld(WORKSPACE.clip(world.prior_m))
    drive(ex, respond, 80)
    src = np.array(ex.sources[40:])
    c0 = ex.corrections_m[40:, 0]  # the grasp row's x
    # the task VAE learned the best returns (c0 > 0), the exploration VAE the biggest changes (c0 < 0); the elites
    # of 40 draws at 5 cm std sit ~7 cm either side, far beyond the ~1 cm standard error of each group's mean
    assert c0[src == "task"].mean() > 0.03
    assert c0[src == "explore"].mean() < -0.03


def test_exploration_vae_is_used_with_the_stated_probability():
    world = FakeWorld("pick", noise_m=0.04, seed=0)
    ex = whirl(world, batch_size=50, elite_count=5, explore_prob=0.3, **FAST)
    drive(ex, world.feedback, 250)
    src = np.array(ex.sources)
    assert src[0] == "prior" and set(src[1:50]) == {"task"}  # no exploration VAE before the first refit
    later = src[50:]
    assert set(later) <= {"task", "explore"}
    k = int(np.count_nonzero(later == "explore"))
    # 200 Bernoulli(0.3) draws at this seed: a two-sided binomial test must not reject at the 0.1% level
    assert binomial_p_value(k, later.size, 0.3) > 1e-3, k
    for p, expected in ((0.0, {"task"}), (1.0, {"explore"})):
        ex = whirl(world, batch_size=10, elite_count=5, explore_prob=p, **FAST)
        drive(ex, world.feedback, 30)
        assert set(ex.sources[10:]) == expected


def test_plans_are_clipped_into_the_workspace_and_keep_the_prior_gripper():
    world = FakeWorld("move", noise_m=0.04, seed=0)
    tight = Box(lower=np.array([0.3, -0.3, 0.66]), upper=np.array([0.62, 0.3, 0.9]))  # the home row is above it
    ex = WhirlExplorer(
        world.problem(tight), registry=Registry(), seed=5, batch_size=10, elite_count=3, init_std_m=0.3, **FAST
    )
    plans = drive(ex, world.feedback, 30)
    prior = tight.clip(world.prior_m)
    np.testing.assert_array_equal(plans[0].positions_m, prior)
    pos = np.stack([p.positions_m for p in plans])
    assert np.all(tight.contains(pos.reshape(-1, 3)))
    assert np.mean(np.any(pos[1:] == tight.upper, axis=-1) | np.any(pos[1:] == tight.lower, axis=-1)) > 0.5
    assert all(np.array_equal(p.gripper, world.gripper) for p in plans)
    # the corrections the VAEs learn from are the executed ones (after clipping)
    np.testing.assert_array_equal(ex.corrections_m, (pos - prior)[:, 1:].reshape(30, -1))


# learning on the fake world -----------------------------------------------------------------------------------------
def test_batch_mean_return_improves_over_iterations_at_moderate_noise():
    world = FakeWorld("move", noise_m=0.05, seed=1)  # the prior's grasp row is 8 cm off: its replay misses
    # a done test that never passes, so the eight batches run: this measures the learning, not when it stops
    ex = whirl(world, seed=1, batch_size=20, elite_count=6, init_std_m=0.05, freeze_m=1e-9)
    drive(ex, world.feedback, 160)
    assert not ex.done
    means = ex.returns[: ex.returns.size // 20 * 20].reshape(-1, 20).mean(axis=1)
    # the first batch grasps (almost) nothing and scores about the prior's return (-0.34, summed metres over the
    # four rows); once grasps are found the elites carry the object towards the task waypoints. Across seeds 0-11
    # of this world 7 pass this test, the rest never grasp in 160 rollouts (prior grasp errors of 12-15 cm against
    # a 5 cm initial spread): WHIRL's plateau problem, not a flake of this seed.
    assert means[0] < -0.3, means
    assert means[-2:].mean() > means[0] + 0.2, means
    assert np.mean(np.diff(means) > 0) >= 0.5, means


def test_done_exactly_when_the_fake_world_is_solved():
    world = FakeWorld("pick", noise_m=0.04, seed=0)
    ex = whirl(world, seed=0, batch_size=20, elite_count=6, init_std_m=0.05)
    for _ in range(300):
        plan = ex.ask()
        ex.tell(world.feedback(plan))
        assert ex.done is world.solved(plan, ex.params.freeze_m)
        if ex.done:
            break
    assert ex.done and world.solved(ex.solution, ex.params.freeze_m)
    assert ex.rollouts > 20 and ex.refits >= 1  # it took learning: the prior and the first batch did not solve it
