"""Tests of view_core.testing: each checker passes a conforming plugin and catches a plugin breaking each rule.

For every group a small conforming plugin is defined here, and each broken variant changes one behaviour of it;
the test asserts that the rule named for the variant fails (other rules may fail with it: a plugin broken one way
can break more than one promise).
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from plugin_fakes import registry_with
from pydantic import ConfigDict, Field

from view_core.errors import (
    AskTellOrderError,
    NotFittedError,
    PluginContractError,
    PluginNotFoundError,
    RobotNotConnectedError,
    ShapeError,
)
from view_core.interfaces import (
    Compressor,
    Explorer,
    HandDetection,
    HandDetector,
    ObjectDetection,
    ObjectDetector,
    Optimizer,
    Residual,
    Sampler,
)
from view_core.model import Box, Plan, RolloutResult
from view_core.params import NoParams, Params, parse_params
from view_core.testing import (
    CheckReport,
    CheckResult,
    FakeWorld,
    KeepEveryK,
    check_compressor,
    check_explorer,
    check_hand_detector,
    check_object_detector,
    check_optimizer,
    check_plugin,
    check_residual,
    check_robot,
    check_sampler,
    detector_images,
    exploration_bench,
    keep_every_k,
    synthetic_trajectories,
)
from view_core.testing.synthetic import BLUE_RGB, DETECTOR_LABELS, RED_RGB, SKIN_RGB, detector_frames


def failed(report: CheckReport) -> set[str]:
    return {r.rule for r in report.failures}


def assert_passes(report: CheckReport) -> None:
    assert report.ok, report.summary()
    assert report.results, "a checker that checks nothing"


def assert_catches(report: CheckReport, rule: str) -> None:
    assert rule in report.rules, f"{rule} was not checked; checked: {report.rules}"
    assert rule in failed(report), f"{rule} passed for a plugin that breaks it\n{report.summary()}"
    assert report.result(rule).reason, "a failure must say why"


class Counter:
    """A process-wide counter: the source of deliberately non-reproducible behaviour in the broken variants."""

    value = itertools.count(1)

    @classmethod
    def next(cls) -> int:
        return next(cls.value)


# reports ----------------------------------------------------------------------------------------------------------
def test_report_lists_failures_and_raises_naming_each_rule():
    report = CheckReport(
        subject="compressors:x",
        group="compressors",
        results=[
            CheckResult(rule="a", passed=True),
            CheckResult(rule="b", passed=False, reason="b broke"),
            CheckResult(rule="c", passed=True, reason="not checked: why", skipped=True),
            CheckResult(rule="d", passed=False, reason="d broke"),
        ],
    )
    assert not report.ok
    assert [r.rule for r in report.failures] == ["b", "d"]
    assert report.result("c").skipped
    with pytest.raises(KeyError, match="no rule 'z'"):
        report.result("z")
    with pytest.raises(PluginContractError, match=r"compressors:x breaks 2 rule\(s\).*b: b broke; d: d broke"):
        report.raise_on_failure()
    assert json.loads(json.dumps(report.to_dict()))["results"][1] == {
        "rule": "b",
        "passed": False,
        "reason": "b broke",
        "skipped": False,
    }
    assert "2 of 4 rules passed" in report.summary()
    CheckReport(subject="s", group="g", results=[CheckResult(rule="a", passed=True)]).raise_on_failure()


# synthetic inputs -------------------------------------------------------------------------------------------------
def test_synthetic_inputs_are_seeded_and_cover_the_cases():
    a, b = synthetic_trajectories(3), synthetic_trajectories(3)
    assert set(a) == {"2 samples", "still", "contact changes", "long"}
    assert all(np.array_equal(a[k].positions_m, b[k].positions_m) for k in a)
    assert len(a["2 samples"]) == 2 and len(a["long"]) == 2000
    assert keep_every_k(a["contact changes"], 1000).tolist() == [0, 12, 22, 23, 30, 35, 36, 39]
    frames = detector_images()
    assert frames["black"].max() == 0 and frames["edge"].shape == (120, 80, 3)


def test_the_detector_frames_segmentation_labels_exactly_the_painted_shapes():
    images = detector_images(5)
    by_name = {name: k for k, name in DETECTOR_LABELS.items()}
    for name, frame in detector_frames(5).items():
        rgb, ids = images[name], frame.segmentation
        np.testing.assert_array_equal(frame.rgb, rgb)
        assert ids.dtype == np.uint16 and ids.shape == rgb.shape[:2] and np.isnan(frame.depth_m).all()
        assert dict(frame.segmentation_labels) == DETECTOR_LABELS
        if name in ("black", "noise", "tiny"):
            assert not ids.any()
            continue
        for colour, labels in ((SKIN_RGB, ("hand", "hand_palm")), (RED_RGB, ("cup",)), (BLUE_RGB, ("block",))):
            painted = np.all(rgb == colour, axis=2)
            np.testing.assert_array_equal(painted, np.isin(ids, [by_name[x] for x in labels]))
    assert (detector_frames()["scene"].segmentation == by_name["hand_palm"]).any()  # the disc, where the cup is not


def test_the_exploration_bench_is_the_learn_loops_problem():
    bench = exploration_bench(seed=1)
    sub = bench.problem.subtask
    assert sub.n_waypoints == 3 and sub.grasp_index == 1  # home, grasp, lift: the demonstration's keyframes
    fb = bench.feedback(bench.prior_plan())
    assert fb.rewards.shape == (3,) and not fb.held_at(2)  # the noisy prior misses: the grasp search must run
    exact = exploration_bench(noise_std_m=0.0, object_noise_std_m=0.0, seed=1)
    fb = exact.feedback(exact.prior_plan())
    assert fb.held_at(2) and np.allclose(fb.rewards, 0.0)


# the shared params.* rules, on compressors --------------------------------------------------------------------------
class StrideParams(Params):
    stride_samples: int = Field(2, ge=1, description="keep every this many samples")


class Stride(Compressor):
    """Every k-th sample and the last: a conforming compressor."""

    Params: ClassVar[type[Params]] = StrideParams

    def __init__(self, **params: Any) -> None:
        self.params = parse_params("Stride", StrideParams, params)

    def stride(self) -> int:
        return self.params.stride_samples

    def compress(self, trajectory):
        n = len(trajectory)
        return np.unique(np.r_[np.arange(0, n, self.stride()), n - 1]).astype(np.int64)


class DuckStride:
    """Not a Compressor subclass and no Params: a duck-typed third-party compressor."""

    def compress(self, trajectory):
        return np.arange(len(trajectory), dtype=np.int64)


def test_conforming_compressors_pass():
    assert_passes(check_compressor(Stride))
    assert_passes(check_compressor(KeepEveryK))
    duck = check_compressor(DuckStride)
    assert_passes(duck)
    assert duck.result("params.model").skipped and "declares no Params model" in duck.result("params.model").reason


class NotAModel(Stride):
    Params = dict  # type: ignore[assignment]


class LooseParams(StrideParams):
    model_config = ConfigDict(frozen=False)


class Loose(Stride):
    Params = LooseParams


class RequiredParams(Params):
    stride_samples: int


class Required(Stride):
    Params = RequiredParams

    def __init__(self, **params: Any) -> None:
        self.params = StrideParams()


class Undeclared(Stride):
    Params = NoParams

    def __init__(self, *, stride_samples: int = 2) -> None:
        self.params = StrideParams(stride_samples=stride_samples)


class Unaccepted(Stride):
    def __init__(self) -> None:
        self.params = StrideParams()


class Unwired(Stride):
    def __init__(self, **params: Any) -> None:
        if params:
            raise TypeError("Unwired takes no parameters")
        self.params = StrideParams()


@pytest.mark.parametrize(
    ("variant", "rule"),
    [
        (NotAModel, "params.model"),
        (Loose, "params.model"),
        (Required, "params.defaults"),
        (Undeclared, "params.constructor"),
        (Unaccepted, "params.constructor"),
        (Unwired, "params.explicit_defaults"),
    ],
)
def test_params_rules_catch(variant, rule):
    assert_catches(check_compressor(variant), rule)


# compressors ------------------------------------------------------------------------------------------------------
class Exploding(Stride):
    def __init__(self, **params: Any) -> None:
        raise RuntimeError("cannot build")


class AsList(Stride):
    def compress(self, trajectory):
        return super().compress(trajectory).tolist()


class Backwards(Stride):
    def compress(self, trajectory):
        return super().compress(trajectory)[::-1].copy()


class PastTheEnd(Stride):
    def compress(self, trajectory):
        return np.r_[super().compress(trajectory), len(trajectory)].astype(np.int64)


class DropsFirst(Stride):
    def compress(self, trajectory):
        return super().compress(trajectory)[1:]


class Restless(Stride):
    def stride(self) -> int:
        return 2 + Counter.next() % 5


class Moody(Stride):
    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self.mood = 2 + Counter.next() % 5

    def stride(self) -> int:
        return self.mood


class Scribbler(Stride):
    def compress(self, trajectory):
        trajectory.positions_m.setflags(write=True)
        trajectory.positions_m[0, 0] += 1.0
        return super().compress(trajectory)


@pytest.mark.parametrize(
    ("variant", "rule"),
    [
        (Exploding, "construct"),
        (AsList, "indices.contract"),
        (Backwards, "indices.contract"),
        (PastTheEnd, "indices.contract"),
        (DropsFirst, "indices.first"),
        (Restless, "determinism.repeat"),
        (Moody, "determinism.fresh"),
        (Scribbler, "input.unchanged"),
    ],
)
def test_compressor_rules_catch(variant, rule):
    assert_catches(check_compressor(variant), rule)


def test_a_failed_construction_stops_the_check_and_says_why():
    report = check_compressor(Exploding)
    assert report.rules == ["construct"]
    assert report.result("construct").reason == "raised RuntimeError: cannot build"


# samplers ---------------------------------------------------------------------------------------------------------
class FarParams(Params):
    tie_tol_m: float = Field(1e-9, ge=0.0, le=1.0)


class Far(Sampler):
    """The unvisited row farthest from the visited set; ties broken by its own generator."""

    Params: ClassVar[type[Params]] = FarParams

    def __init__(self, *, seed, **params: Any) -> None:
        self.params = parse_params("Far", FarParams, params)
        self.rng = np.random.default_rng(seed)

    def select(self, unvisited, visited):
        d = np.linalg.norm(unvisited[:, None] - visited[None], axis=2).min(axis=1)
        best = np.flatnonzero(d >= d.max() - self.params.tie_tol_m)
        return int(self.rng.choice(best))


class FloatRow(Far):
    def select(self, unvisited, visited):
        return float(super().select(unvisited, visited))


class PastLastRow(Far):
    def select(self, unvisited, visited):
        return unvisited.shape[0]


class NeedsTwo(Far):
    def select(self, unvisited, visited):
        if visited.shape[0] < 2:
            raise ValueError("needs two visited points")
        return super().select(unvisited, visited)


class IntSeedOnly(Far):
    def __init__(self, *, seed, **params: Any) -> None:
        super().__init__(seed=int(seed), **params)


class Unseeded(Far):
    def select(self, unvisited, visited):
        return Counter.next() % unvisited.shape[0]


class Marker(Far):
    def select(self, unvisited, visited):
        visited[0] = 0.0
        return super().select(unvisited, visited)


def test_a_conforming_sampler_passes():
    assert_passes(check_sampler(Far))


@pytest.mark.parametrize(
    ("variant", "rule"),
    [
        (FloatRow, "select.row"),
        (PastLastRow, "select.row"),
        (NeedsTwo, "select.one_visited"),
        (IntSeedOnly, "seed.sequence"),
        (Unseeded, "determinism.seed"),
        (Marker, "input.unchanged"),
    ],
)
def test_sampler_rules_catch(variant, rule):
    assert_catches(check_sampler(variant), rule)


# optimizers -------------------------------------------------------------------------------------------------------
class RandomParams(Params):
    explore_prob: float = Field(0.5, ge=0.0, le=1.0)


class Random(Optimizer):
    """Uniform in the box or near the best point: a conforming optimizer on the core's ask/tell."""

    Params: ClassVar[type[Params]] = RandomParams

    def __init__(self, bounds, *, seed, x0=None, **params: Any) -> None:
        super().__init__(bounds, seed=seed, x0=x0)
        self.params = parse_params("Random", RandomParams, params)
        self.rng = np.random.default_rng(self.seed_sequence)

    def _ask(self):
        lo, hi = self.bounds.lower, self.bounds.upper
        if self.best is None or self.rng.random() < self.params.explore_prob:
            return self.rng.uniform(lo, hi)
        return self.best[0] + self.rng.normal(0.0, 0.1, lo.shape) * (hi - lo)


class LaxOptimizer:
    """A duck-typed optimizer with its own ask/tell; ``lax`` names the order checks it leaves out."""

    lax: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, bounds, *, seed, x0=None) -> None:
        self.bounds, self.x0, self.pending, self.n = bounds, x0, None, 0
        self.rng = np.random.default_rng(seed)

    def ask(self):
        if self.pending is not None and "ask_twice" not in self.lax:
            raise AskTellOrderError("ask twice")
        x = self.x0 if (self.x0 is not None and self.n == 0) else self.rng.uniform(self.bounds.lower, self.bounds.upper)
        self.pending = np.array(x, dtype=np.float64)
        return self.pending.copy()

    def tell(self, x, value):
        if self.pending is None and "tell_without_ask" not in self.lax:
            raise AskTellOrderError("tell without ask")
        if self.pending is not None and not np.allclose(x, self.pending) and "tell_other_point" not in self.lax:
            raise AskTellOrderError("another point")
        if not np.isfinite(value) and "non_finite" not in self.lax:
            raise ShapeError("not finite")
        self.pending = None
        self.n += 1


def lax(*checks: str) -> type:
    return type("Lax_" + "_".join(checks), (LaxOptimizer,), {"lax": frozenset(checks)})


class IgnoresX0(Random):
    def __init__(self, bounds, *, seed, x0=None, **params: Any) -> None:
        super().__init__(bounds, seed=seed, x0=None, **params)


class Strays(Random):
    def ask(self):
        x = super().ask()
        return x if self.n_told == 0 else x + 100.0


class IntSeedOptimizer(Random):
    def __init__(self, bounds, *, seed, x0=None, **params: Any) -> None:
        super().__init__(bounds, seed=int(seed), x0=x0, **params)


class UnseededOptimizer(Random):
    def _ask(self):
        return self.bounds.lower + (self.bounds.upper - self.bounds.lower) * ((Counter.next() % 97) / 97.0)


class FlatAverse(Random):
    def _ask(self):
        if np.any(self.bounds.upper == self.bounds.lower):
            raise ValueError("a degenerate box")
        return super()._ask()


def test_conforming_optimizers_pass():
    assert_passes(check_optimizer(Random))
    assert_passes(check_optimizer(LaxOptimizer))


@pytest.mark.parametrize(
    ("variant", "rule"),
    [
        (IgnoresX0, "ask.x0_first"),
        (Strays, "ask.bounds"),
        (lax("ask_twice"), "order.ask_twice"),
        (lax("tell_without_ask"), "order.tell_without_ask"),
        (lax("tell_other_point"), "order.tell_other_point"),
        (lax("non_finite"), "tell.non_finite"),
        (IntSeedOptimizer, "seed.sequence"),
        (UnseededOptimizer, "determinism.seed"),
        (FlatAverse, "bounds.zero_width"),
    ],
)
def test_optimizer_rules_catch(variant, rule):
    assert_catches(check_optimizer(variant), rule)


# explorers --------------------------------------------------------------------------------------------------------
class ReplayParams(Params):
    jitter_m: float = Field(0.01, ge=0.0, le=0.1)
    max_rollouts: int = Field(8, ge=1)


class Replay(Explorer):
    """Replays the prior, jittering the grasp until it holds (or gives up): a conforming explorer."""

    Params: ClassVar[type[Params]] = ReplayParams

    def __init__(self, problem, *, registry, seed, **params: Any) -> None:
        super().__init__(problem, registry=registry, seed=seed)
        self.params = parse_params("Replay", ReplayParams, params)
        self.rng = np.random.default_rng(self.seed_sequence)
        hand = problem.subtask.prior.hand
        self.prior = problem.workspace.clip(np.asarray(hand.positions_m))
        self.gripper = np.asarray(hand.gripper)
        self.told = 0
        self._solution = None

    def positions(self):
        pos = self.prior.copy()
        if self.told:
            pos[self.problem.subtask.grasp_index] += self.rng.normal(0.0, self.params.jitter_m, 3)
        return self.problem.workspace.clip(pos)

    def _ask(self):
        pos = self.positions()
        return Plan(positions_m=pos, gripper=self.gripper, index=np.arange(len(pos)))

    def _tell(self, feedback):
        self.told += 1
        if feedback.held_at(self.problem.subtask.grasp_index + 1) or self.told >= self.params.max_rollouts:
            self._solution = feedback.plan

    @property
    def done(self):
        return self._solution is not None

    @property
    def phase(self):
        return "grasp"

    @property
    def solution(self):
        return self._solution


class LaxExplorer:
    """A duck-typed explorer replaying the prior once; ``lax`` names the order checks it leaves out."""

    lax: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, problem, *, registry, seed) -> None:
        self.problem, self.pending, self._solution = problem, None, None
        hand = problem.subtask.prior.hand
        self.plan = Plan(
            positions_m=problem.workspace.clip(np.asarray(hand.positions_m)),
            gripper=hand.gripper,
            index=np.arange(len(hand)),
        )

    def ask(self):
        if self.pending is not None and "ask_twice" not in self.lax:
            raise AskTellOrderError("ask twice")
        if self._solution is not None and "ask_after_done" not in self.lax:
            raise AskTellOrderError("done")
        self.pending = self.plan
        return self.plan

    def tell(self, feedback):
        if self.pending is None and "tell_without_ask" not in self.lax:
            raise AskTellOrderError("tell without ask")
        plan = getattr(feedback, "plan", None)
        if plan is None and "not_feedback" not in self.lax:
            raise ShapeError("not a Feedback")
        if plan is not None and not plan.same_as(self.plan) and "tell_other_plan" not in self.lax:
            raise AskTellOrderError("another plan")
        self.pending = None
        self._solution = self.plan

    done = property(lambda self: self._solution is not None)
    phase = property(lambda self: "grasp")
    solution = property(lambda self: self._solution)


def lax_explorer(*checks: str) -> type:
    return type("LaxExplorer_" + "_".join(checks), (LaxExplorer,), {"lax": frozenset(checks)})


class FailsLater(Replay):
    def _ask(self):
        if self.told >= 2:
            raise RuntimeError("out of ideas")
        return super()._ask()


class ExactAverse(Replay):
    def _tell(self, feedback):
        if np.all(feedback.rewards == 0.0):
            raise ValueError("a perfect replay was not expected")
        super()._tell(feedback)


class BadPhase(Replay):
    @property
    def phase(self):
        return "explore"


class RowsPastTheEnd(Replay):
    def _ask(self):
        plan = super()._ask()
        return Plan(positions_m=plan.positions_m, gripper=plan.gripper, index=plan.index + 1)


class Unclipped(Replay):
    def positions(self):
        return super().positions() + np.array([0.0, 0.0, 1.0])


class PartialSolution(Replay):
    @property
    def solution(self):
        sol = self._solution
        return None if sol is None else Plan(positions_m=sol.positions_m[:2], gripper=sol.gripper[:2], index=[0, 1])


class IntSeedExplorer(Replay):
    def __init__(self, problem, *, registry, seed, **params: Any) -> None:
        super().__init__(problem, registry=registry, seed=int(seed), **params)


class UnseededExplorer(Replay):
    def positions(self):
        return self.problem.workspace.clip(self.prior + 0.001 * (Counter.next() % 13))


class NeverDone(Replay):
    @property
    def done(self):
        return False


def test_conforming_explorers_pass():
    assert_passes(check_explorer(Replay))
    assert_passes(check_explorer(LaxExplorer))


def test_an_explorer_that_is_never_done_skips_the_done_rules_and_says_so():
    report = check_explorer(NeverDone, budget=5)
    assert_passes(report)
    for rule in ("solution.rows", "order.ask_after_done"):
        assert report.result(rule).skipped and "not done after 5 rollouts" in report.result(rule).reason


@pytest.mark.parametrize(
    ("variant", "rule"),
    [
        (FailsLater, "run"),
        (ExactAverse, "run.exact_prior"),
        (BadPhase, "phase"),
        (RowsPastTheEnd, "plans.rows"),
        (Unclipped, "plans.workspace"),
        (PartialSolution, "solution.rows"),
        (lax_explorer("ask_after_done"), "order.ask_after_done"),
        (lax_explorer("tell_without_ask"), "order.tell_without_ask"),
        (lax_explorer("ask_twice"), "order.ask_twice"),
        (lax_explorer("tell_other_plan"), "order.tell_other_plan"),
        (lax_explorer("not_feedback"), "tell.not_feedback"),
        (IntSeedExplorer, "seed.sequence"),
        (UnseededExplorer, "determinism.seed"),
    ],
)
def test_explorer_rules_catch(variant, rule):
    assert_catches(check_explorer(variant), rule)


# robots -----------------------------------------------------------------------------------------------------------
class OnceOnly(FakeWorld):
    def connect(self):
        if self._connected:
            raise RuntimeError("already connected")
        super().connect()


class FlatWorkspace(FakeWorld):
    @property
    def workspace(self):
        return Box(lower=np.zeros(2), upper=np.ones(2))


class NamedCamera(FakeWorld):
    @property
    def camera(self):
        return "the overhead one"


class ListHome(FakeWorld):
    @property
    def home_position_m(self):
        return [0.3, 0.0, 1.1]


class HomeSick(FakeWorld):
    def home(self):
        raise RuntimeError("cannot go home")


class ShortRollout(FakeWorld):
    def execute(self, plan, *, render=False):
        r = super().execute(plan)
        m = len(r) - 1
        return RolloutResult(
            ee_positions_m=r.ee_positions_m[:m],
            object_positions_m=r.object_positions_m[:m],
            holding=r.holding[:m],
            object_start_m=r.object_start_m,
            object_final_m=r.object_final_m,
            object_upright=True,
        )


class Drifting(FakeWorld):
    def execute(self, plan, *, render=False):
        shifted = Plan(positions_m=plan.positions_m + 1e-4 * self.executed, gripper=plan.gripper, index=plan.index)
        return super().execute(shifted)


class Trusting(FakeWorld):
    def execute(self, plan, *, render=False):
        self._live("execute")
        return self._simulate(plan, self._cup)


class ArraySceneWorld(FakeWorld):
    def sample_scene(self, task, rng):
        return super().sample_scene(task, rng).object_position_m


class PriorOnlyWorld(FakeWorld):
    def demonstrate(self, task, scene, rng):
        return super().demonstrate(task, scene, rng).prior


class Brittle(FakeWorld):
    def close(self):
        if not self._connected:
            raise RuntimeError("not open")
        super().close()


class Sticky(FakeWorld):
    def close(self):
        pass


class AlwaysOn(FakeWorld):
    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self._connected = True


class Anonymous(FakeWorld):
    def __enter__(self):
        self.connect()


class ArmOnly(FakeWorld):
    sample_scene = None  # type: ignore[assignment]


def test_conforming_robots_pass():
    assert_passes(check_robot(FakeWorld))
    assert_passes(check_robot(lambda: FakeWorld(chain=True)))
    arm = check_robot(ArmOnly)
    assert_passes(arm)
    assert arm.result("demonstrator.demonstrate").skipped


def test_the_robot_checker_closes_what_it_opened():
    worlds = []

    def factory():
        worlds.append(FakeWorld())
        return worlds[-1]

    check_robot(factory)
    assert worlds and all(not w._connected for w in worlds)


@pytest.mark.parametrize(
    ("variant", "rule"),
    [
        (OnceOnly, "lifecycle.connect"),
        (FlatWorkspace, "props.workspace"),
        (NamedCamera, "props.camera"),
        (ListHome, "props.home"),
        (HomeSick, "lifecycle.run"),
        (ShortRollout, "result.shapes"),
        (Drifting, "determinism.reset"),
        (Trusting, "execute.rejects_non_plan"),
        (ArraySceneWorld, "demonstrator.sample_scene"),
        (PriorOnlyWorld, "demonstrator.demonstrate"),
        (Brittle, "lifecycle.close_twice"),
        (Sticky, "lifecycle.after_close"),
        (AlwaysOn, "lifecycle.not_connected"),
        (Anonymous, "context_manager"),
    ],
)
def test_robot_rules_catch(variant, rule):
    assert_catches(check_robot(variant), rule)


def test_use_before_connect_must_raise_robot_not_connected():
    report = check_robot(AlwaysOn)
    assert "RobotNotConnectedError" in report.result("lifecycle.not_connected").reason
    with pytest.raises(RobotNotConnectedError):
        FakeWorld().home()


# detectors --------------------------------------------------------------------------------------------------------
def colour_box(rgb: np.ndarray, colour: tuple[int, int, int]) -> tuple[np.ndarray, int] | None:
    """(x0, y0, x1, y1) around the pixels of exactly ``colour``, and their count; None when there are none."""
    mask = np.all(rgb == np.array(colour, dtype=np.uint8), axis=2)
    if not mask.any():
        return None
    ys, xs = np.nonzero(mask)
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], dtype=np.float64), int(mask.sum())


class SkinParams(Params):
    min_area_px: int = Field(1, ge=1)


class Skin(HandDetector):
    """Finds the test frames' skin colour exactly: a conforming hand detector."""

    Params: ClassVar[type[Params]] = SkinParams

    def __init__(self, **params: Any) -> None:
        self.params = parse_params("Skin", SkinParams, params)

    def detect(self, rgb):
        found = colour_box(rgb, SKIN_RGB)
        if found is None or found[1] < self.params.min_area_px:
            return None
        box, count = found
        area = (box[2] - box[0]) * (box[3] - box[1])
        wrist = np.array([(box[0] + box[2]) / 2, box[3]])
        return HandDetection(box_px=box, wrist_px=wrist, contact=False, score=count / area)


class HandAsDict(Skin):
    def detect(self, rgb):
        d = super().detect(rgb)
        return None if d is None else {"box_px": d.box_px}


class SwappedAxes(Skin):
    def detect(self, rgb):
        d = super().detect(rgb)
        if d is None:
            return None
        x0, y0, x1, y1 = d.box_px
        return HandDetection(box_px=np.array([y0, x0, y1, x1]), wrist_px=d.wrist_px, contact=False, score=d.score)


class WristBelowFrame(Skin):
    def detect(self, rgb):
        d = super().detect(rgb)
        if d is None:
            return None
        return HandDetection(box_px=d.box_px, wrist_px=d.wrist_px + [0, 1000], contact=False, score=d.score)


class Overconfident(Skin):
    def detect(self, rgb):
        d = super().detect(rgb)
        return None if d is None else HandDetection(box_px=d.box_px, wrist_px=d.wrist_px, contact=False, score=1.5)


class SeesGhosts(Skin):
    def detect(self, rgb):
        d = super().detect(rgb)
        if d is None and rgb.size > 3:
            return HandDetection(box_px=np.zeros(4), wrist_px=np.zeros(2), contact=False, score=0.1)
        return d


class Annotator(Skin):
    def detect(self, rgb):
        d = super().detect(rgb)
        rgb[0, 0] = (0, 255, 0)
        return d


class Flickering(Skin):
    def detect(self, rgb):
        d = super().detect(rgb)
        if d is None:
            return None
        jitter = 0.01 * (Counter.next() % 7)
        return HandDetection(box_px=d.box_px, wrist_px=d.wrist_px, contact=False, score=max(0.0, d.score - jitter))


def test_a_conforming_hand_detector_passes():
    report = check_hand_detector(Skin)
    assert_passes(report)


class LabelledHand(HandDetector):
    """Reads the hand from the frame's segmentation (as ``sim-truth``), which the checker's frames carry."""

    def detect(self, rgb):
        raise NotImplementedError("needs a frame's segmentation")

    def detect_frame(self, frame):
        hand = [k for k, name in frame.segmentation_labels.items() if name in ("hand", "hand_palm")]
        mask = np.isin(frame.segmentation, hand)
        if not mask.any():
            return None
        ys, xs = np.nonzero(mask)
        box = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], dtype=np.float64)
        return HandDetection(box_px=box, wrist_px=np.array([xs.mean(), ys.mean()]), contact=False, score=1.0)


class ErasesLabels(LabelledHand):
    def detect_frame(self, frame):
        d = super().detect_frame(frame)
        frame.segmentation[:] = 0
        return d


class DuckSkin:
    """A duck-typed hand detector (no base class, so no detect_frame): the checker calls its detect."""

    Params = SkinParams

    def __init__(self, **params: Any) -> None:
        self.skin = Skin(**params)

    def detect(self, rgb):
        return self.skin.detect(rgb)


def test_detectors_are_given_frames_with_segmentation_and_duck_typed_ones_their_images():
    assert_passes(check_hand_detector(LabelledHand))
    assert_passes(check_hand_detector(DuckSkin))
    assert_catches(check_hand_detector(ErasesLabels), "input.unchanged")
    assert "changed the frame's segmentation" in check_hand_detector(ErasesLabels).result("input.unchanged").reason


@pytest.mark.parametrize(
    ("variant", "rule"),
    [
        (HandAsDict, "detect.type"),
        (SwappedAxes, "detect.boxes"),
        (WristBelowFrame, "detect.boxes"),
        (Overconfident, "detect.score"),
        (SeesGhosts, "detect.empty"),
        (Annotator, "input.unchanged"),
        (Flickering, "determinism.repeat"),
    ],
)
def test_hand_detector_rules_catch(variant, rule):
    assert_catches(check_hand_detector(variant), rule)


class Colours(ObjectDetector):
    """Finds the test frames' red cup and blue block by their exact colours: a conforming object detector."""

    COLOURS: ClassVar[dict[str, tuple[int, int, int]]] = {"cup": RED_RGB, "block": (30, 60, 200)}

    def detect(self, rgb):
        out = []
        for tag, colour in self.COLOURS.items():
            found = colour_box(rgb, colour)
            if found is not None:
                box, count = found
                out.append(ObjectDetection(tag=tag, box_px=box, score=count / ((box[2] - box[0]) * (box[3] - box[1]))))
        return sorted(out, key=lambda d: -d.score)


class AsTuple(Colours):
    def detect(self, rgb):
        return tuple(super().detect(rgb))


class InsideOut(Colours):
    def detect(self, rgb):
        return [ObjectDetection(tag=d.tag, box_px=d.box_px[[2, 1, 0, 3]], score=d.score) for d in super().detect(rgb)]


class Untagged(Colours):
    def detect(self, rgb):
        return [ObjectDetection(tag="", box_px=d.box_px, score=d.score) for d in super().detect(rgb)]


class LeastFirst(Colours):
    def detect(self, rgb):
        out = super().detect(rgb)
        if out:
            out.append(ObjectDetection(tag="shadow", box_px=out[0].box_px, score=out[0].score / 2))
        return out[::-1]


class Hallucinates(Colours):
    def detect(self, rgb):
        return super().detect(rgb) or [ObjectDetection(tag="cup", box_px=np.zeros(4), score=0.05)]


def test_a_conforming_object_detector_passes():
    report = check_object_detector(Colours)
    assert_passes(report)
    assert report.result("params.model").passed  # ObjectDetector's NoParams


@pytest.mark.parametrize(
    ("variant", "rule"),
    [
        (AsTuple, "detect.type"),
        (InsideOut, "detect.boxes"),
        (Untagged, "detect.boxes"),
        (LeastFirst, "detect.score"),
        (Hallucinates, "detect.empty"),
    ],
)
def test_object_detector_rules_catch(variant, rule):
    assert_catches(check_object_detector(variant), rule)


# residuals --------------------------------------------------------------------------------------------------------
class OffsetParams(Params):
    max_offset_m: float = Field(0.5, gt=0.0)


class Offset(Residual):
    """Learns the mean offset, with a seeded jitter so determinism has something to check: a conforming residual."""

    Params: ClassVar[type[Params]] = OffsetParams

    def __init__(self, *, seed, **params: Any) -> None:
        self.params = parse_params("Offset", OffsetParams, params)
        self.rng = np.random.default_rng(seed)
        self.offset = None

    def fit(self, priors_m, solved_m):
        diff = np.asarray(solved_m) - np.asarray(priors_m)
        self.offset = np.clip(diff.mean(axis=0), -self.params.max_offset_m, self.params.max_offset_m)
        self.offset = self.offset + self.rng.normal(0.0, 1e-6, 3)
        return {"n": int(diff.shape[0])}

    def predict(self, waypoints_m):
        if self.offset is None:
            raise NotFittedError("fit first")
        return np.tile(self.offset, (np.asarray(waypoints_m).shape[0], 1))

    def save(self, path):
        Path(path).write_text(json.dumps({"offset": self.offset.tolist()}))

    @classmethod
    def load(cls, path):
        model = cls(seed=0)
        model.offset = np.array(json.loads(Path(path).read_text())["offset"])
        return model


class ZerosBeforeFit(Offset):
    def predict(self, waypoints_m):
        if self.offset is None:
            return np.zeros((np.asarray(waypoints_m).shape[0], 3))
        return super().predict(waypoints_m)


class NoStats(Offset):
    def fit(self, priors_m, solved_m):
        super().fit(priors_m, solved_m)


class OneRow(Offset):
    def predict(self, waypoints_m):
        return super().predict(waypoints_m)[0]


class Lossy(Offset):
    def save(self, path):
        Path(path).write_text(json.dumps({"offset": [round(v, 3) for v in self.offset.tolist()]}))


class IntSeedResidual(Offset):
    def __init__(self, *, seed, **params: Any) -> None:
        super().__init__(seed=int(seed), **params)


class UnseededResidual(Offset):
    def __init__(self, *, seed, **params: Any) -> None:
        super().__init__(seed=Counter.next(), **params)


class InPlace(Offset):
    def fit(self, priors_m, solved_m):
        out = super().fit(priors_m, solved_m)
        priors_m += self.offset
        return out


def test_a_conforming_residual_passes():
    assert_passes(check_residual(Offset))


@pytest.mark.parametrize(
    ("variant", "rule"),
    [
        (ZerosBeforeFit, "predict.before_fit"),
        (NoStats, "fit.stats"),
        (OneRow, "predict.shape"),
        (Lossy, "save_load"),
        (IntSeedResidual, "seed.sequence"),
        (UnseededResidual, "determinism.seed"),
        (InPlace, "input.unchanged"),
    ],
)
def test_residual_rules_catch(variant, rule):
    assert_catches(check_residual(variant), rule)


# check_plugin -----------------------------------------------------------------------------------------------------
def test_check_plugin_creates_through_the_registry_and_reports_load_failures():
    reg = registry_with("compressors", stride=Stride, moody=Moody, not_a_class=42)
    good = check_plugin(reg, "viewil.compressors", "stride")
    assert_passes(good)
    assert good.subject == "compressors:stride" and good.rules[0] == "load"
    assert "determinism.fresh" in failed(check_plugin(reg, Compressor, "moody"))
    broken = check_plugin(reg, "compressors", "not-a-class")
    assert broken.rules == ["load"] and "must be a class" in broken.result("load").reason
    with pytest.raises(PluginNotFoundError, match="did you mean 'stride'"):
        check_plugin(reg, "compressors", "strides")


def test_check_plugin_gives_explorers_the_registry_and_robots_their_lifecycle():
    reg = registry_with("explorers", replay=Replay)
    assert_passes(check_plugin(reg, "explorers", "replay"))
    reg = registry_with("robots", fake_world=FakeWorld)
    report = check_plugin(reg, "robots", "fake-world")
    assert_passes(report)
    assert "lifecycle.not_connected" in report.rules
