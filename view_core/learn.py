"""The learn loop: demonstration -> prior -> noise -> compress -> split -> grasp and task exploration.

``run_trial(config, seed)`` is a pure function of its arguments (the campaign engine relies on it): every random
choice draws from generators spawned from ``seed`` in a fixed order — scene, demonstration, noise, camera bias,
explorer — so variants that differ only in compressor or explorer see the same distorted prior.
Every executed rollout counts against the budget, the first prior replay included.

A long-lived caller (a campaign worker, a benchmark process) that runs many trials on one robot owns a ``DemoCache``
and passes it as ``run_trial(..., demos=cache)``: each (task, robot, seed) demonstration is then recorded once, not
once per variant. Without one, ``run_trial`` records its demonstration itself; the result is the same either way.

The demonstration comes from ``config.prior``: "scripted", the robot's own scripted demonstration on a scene drawn
from the seed; "video" or "video-truth", a recording of a person (``view_core.video_prior``: ``config.video``, or
the trial's own recording of (task, clutter, seed), kept in the cache's ``RecordingCache``), the robot reset to
the recording's ``scene.json``.
"""

from __future__ import annotations

import json
import time
import weakref
from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, get_args

import numpy as np

from view_core.camera_observer import CameraObserver, CameraObserverConfig
from view_core.config import VIDEO_PRIOR_FIELDS, LearnConfig
from view_core.demo_record import HumanDemo
from view_core.errors import ConfigError, PluginContractError, ShapeError
from view_core.interfaces import (
    Compressor,
    Demonstrator,
    ExplorationProblem,
    Explorer,
    ObjectDetector,
    Residual,
    Robot,
)
from view_core.model import Demonstration, Feedback, ObjectTrack, Phase, Plan, Prior, RolloutResult, Scene, Subtask
from view_core.noise import make_noise
from view_core.registry import Registry
from view_core.reward import RewardModel
from view_core.split import split_prior
from view_core.tasks import judge
from view_core.video_prior import RecordingCache, VideoPriorKind, video_demonstration

__all__ = ["DemoCache", "RolloutRecord", "TrialResult", "load_plugins", "observed", "prepare_prior", "run_trial"]

PHASES: tuple[str, ...] = get_args(Phase)


@dataclass(frozen=True, kw_only=True)
class RolloutRecord:
    """One executed rollout, for learning curves.

    rewards: per waypoint of the explored subtask's plan; score: their mean over the waypoints after the start (the
    start never moves the object, so it carries no signal); positions_m: the executed plan's waypoints, metres;
    holding_grasp: the explorer's grasp signal at the row after the grasp. With the camera observer also
    holding_physics (the simulator's holding there, for evaluation: how often the two disagree) and occluded_rows
    (waypoints where the camera did not see the object).
    """

    index: int
    subtask: int
    phase: Phase
    rewards: list[float]
    score: float
    positions_m: list[list[float]]
    holding_grasp: bool
    physics_success: bool
    object_lost: bool
    sim_steps: int
    wall_s: float
    holding_physics: bool | None = None
    occluded_rows: int = 0

    def __post_init__(self) -> None:
        if self.phase not in PHASES:
            raise ShapeError(f"RolloutRecord.phase: expected one of {', '.join(PHASES)}, got {self.phase!r}")


def _missing_fields(cls: type, data: Mapping[str, Any]) -> list[str]:
    return [f.name for f in fields(cls) if f.name not in data and f.default is MISSING and f.default_factory is MISSING]


@dataclass(kw_only=True)
class TrialResult:
    """The outcome of one trial. success = the explorer converged on every subtask AND physics agrees."""

    task: str
    seed: int
    success: bool
    rollouts: int
    grasp_rollouts: int
    task_rollouts: int
    waypoints: int
    wall_s: float
    explorer_done: bool
    physics_success: bool
    physics_reason: str
    object_lost_rollouts: int
    prior_waypoints_m: list[list[float]]
    solution_waypoints_m: list[list[float]] | None
    true_waypoints_m: list[list[float]]
    log: list[RolloutRecord] = field(default_factory=list)
    error: str | None = None

    def summary(self) -> dict[str, Any]:
        """The headline numbers, JSON-ready (what ``viewil learn --json`` prints)."""
        keys = (
            "success",
            "rollouts",
            "grasp_rollouts",
            "task_rollouts",
            "waypoints",
            "wall_s",
            "seed",
            "task",
            "explorer_done",
            "physics_success",
            "physics_reason",
            "object_lost_rollouts",
            "error",
        )
        return {k: getattr(self, k) for k in keys}

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrialResult:
        """The inverse of ``to_dict`` (rollout records as dicts or ``RolloutRecord``); ShapeError naming what is
        missing or unknown.
        """
        names = {f.name for f in fields(cls)}
        missing = _missing_fields(cls, data)
        unknown = sorted(k for k in data if k not in names)
        if missing or unknown:
            problems = ([f"lacks {', '.join(missing)}"] if missing else []) + (
                [f"has unknown fields {', '.join(unknown)}"] if unknown else []
            )
            raise ShapeError(f"trial result {' and '.join(problems)}; expected the fields of TrialResult")
        log = []
        for i, rec in enumerate(data.get("log") or []):
            if isinstance(rec, RolloutRecord):
                log.append(rec)
                continue
            if not isinstance(rec, Mapping):
                raise ShapeError(f"trial result log[{i}]: expected a RolloutRecord or a dict, got {type(rec).__name__}")
            lacking = _missing_fields(RolloutRecord, rec)
            if lacking:
                raise ShapeError(f"trial result log[{i}] lacks {', '.join(lacking)}; expected a RolloutRecord's fields")
            log.append(RolloutRecord(**rec))
        return cls(**{**dict(data), "log": log})


def load_plugins(config: LearnConfig, registry: Registry) -> tuple[Compressor, Residual | None]:
    """The trial's compressor and (optional) trained residual, loaded before any rollout so that a bad plugin name,
    parameter or model file fails at once, naming it, without wasting a demonstration.
    """
    compressor: Compressor = registry.create("compressors", config.compressor, **config.compressor_params)
    if config.residual is None:
        return compressor, None
    if config.residual_path is None:
        raise ConfigError(
            "LearnConfig.residual_path: a residual needs the path of a trained model", key="residual_path"
        )
    residual: Residual = registry.load("residuals", config.residual).load(config.residual_path)
    return compressor, residual


def prepare_prior(
    config: LearnConfig,
    demo: Demonstration,
    compressor: Compressor,
    residual: Residual | None,
    noise_rng: np.random.Generator,
    object_rng: np.random.Generator,
) -> tuple[Prior, np.ndarray, np.ndarray]:
    """Distort, compress and (optionally) correct the demonstration's prior.

    Returns the compressed prior, the kept sample indices (K,) into the dense demonstration, and the camera's 3-D
    bias (3,) metres, added to the object's track here and to every rollout's observed object positions by
    ``observed`` (the same fixed camera measures both).
    """
    noisy = make_noise(config.noise_model, std_m=config.noise_std_m).distort(demo, noise_rng)
    offset = object_rng.normal(0.0, config.object_noise_std_m, size=3)
    obj = noisy.obj
    noisy = Prior(
        hand=noisy.hand,
        obj=ObjectTrack(tag=obj.tag, times_s=obj.times_s, positions_m=obj.positions_m + offset, pixels=obj.pixels),
    )
    kept = np.asarray(compressor.compress(noisy.hand), dtype=np.int64)
    if kept.ndim != 1 or kept.size == 0 or kept[0] != 0 or np.any(np.diff(kept) <= 0):
        raise ShapeError(
            f"compressor {config.compressor!r} returned invalid indices {kept.tolist()}: "
            "expected strictly increasing indices starting at 0"
        )
    prior = noisy.take(kept)
    if residual is not None:
        p = prior.hand.positions_m.copy()
        p[1:] = p[1:] + residual.predict(p[1:])
        prior = prior.with_hand_positions(p)
    return prior, kept, offset


def observed(rollout: RolloutResult, bias_m: np.ndarray) -> RolloutResult:
    """The rollout as the camera reports it: its 3-D object positions shifted by the camera's bias (3,) metres.

    The bias (calibration and deprojection error) is the one already on the demonstration's object track, so
    rewards and errors, which compare the two, cancel it, as they do with a real fixed camera; the robot's own
    positions (the hand) do not carry it, so acting on an object estimate (a grasp) still pays it. Pixels come from
    the 2-D detection, not from depth, and are left as measured. The physical judge reads the unshifted rollout.
    """
    b = np.asarray(bias_m, dtype=np.float64)
    return replace(
        rollout,
        object_positions_m=rollout.object_positions_m + b,
        object_start_m=rollout.object_start_m + b,
        object_final_m=rollout.object_final_m + b,
    )


class DemoCache:
    """The last few demonstrations recorded on each long-lived robot, by (task, robot configuration, seed).

    A campaign worker runs every arm of a study on the same seeds, so the same demonstration (a pure function of the
    robot, the task and the seed) would otherwise be re-recorded once per variant and noise level (~60 ms each in
    the simulated world). The object that owns the robot owns the cache and passes it to ``run_trial(demos=...)``.
    Entries are keyed weakly by the robot object, so a closed world's entries go with it; ``size`` is per robot.
    """

    def __init__(self, size: int = 32, *, recordings: RecordingCache | None = None) -> None:
        if size < 1:
            raise ConfigError(f"DemoCache.size: expected >= 1, got {size}", key="size")
        self.size = size
        self.hits = 0
        #: where trials with a video prior and no recording of their own keep the recordings they make
        self.recordings = recordings if recordings is not None else RecordingCache()
        self._by_robot: weakref.WeakKeyDictionary[Any, OrderedDict[str, tuple[Scene, Demonstration]]]
        self._by_robot = weakref.WeakKeyDictionary()

    def get(self, robot: Any, key: str) -> tuple[Scene, Demonstration] | None:
        entries = self._by_robot.get(robot)
        if entries is None or key not in entries:
            return None
        entries.move_to_end(key)
        self.hits += 1
        return entries[key]

    def put(self, robot: Any, key: str, value: tuple[Scene, Demonstration]) -> None:
        entries = self._by_robot.setdefault(robot, OrderedDict())
        entries[key] = value
        while len(entries) > self.size:
            entries.popitem(last=False)

    def __len__(self) -> int:
        return sum(len(entries) for entries in self._by_robot.values())


def _demonstration(
    world: Robot,
    config: LearnConfig,
    seed: int,
    rng_scene: np.random.Generator,
    rng_demo: np.random.Generator,
    demos: DemoCache | None,
    registry: Registry,
) -> tuple[Scene, Demonstration]:
    """The trial's scene and demonstration, recorded on ``world`` or taken from ``demos`` (identical either way)."""
    if config.prior != "scripted":
        return _video_demonstration(world, config, seed, demos, registry)
    if not isinstance(world, Demonstrator):
        raise ConfigError(
            f"robot {config.robot!r} cannot record demonstrations; learn needs a simulated world", key="robot"
        )
    key = json.dumps([config.task, config.robot, config.robot_params, seed], sort_keys=True, default=str)
    hit = demos.get(world, key) if demos is not None else None
    if hit is not None:
        return hit
    scene = world.sample_scene(config.task, rng_scene)
    world.reset(seed=seed, scene=scene)
    demo = world.demonstrate(config.task, scene, rng_demo)
    if demos is not None:
        demos.put(world, key, (scene, demo))
    return scene, demo


def _video_demonstration(
    world: Robot, config: LearnConfig, seed: int, demos: DemoCache | None, registry: Registry
) -> tuple[Scene, Demonstration]:
    """The demonstration of a video prior (``view_core.video_prior``): from ``config.video``, or from the trial's
    own recording of (task, clutter, seed), made once per robot configuration in the cache's ``RecordingCache``.
    """
    robot_key = json.dumps([config.robot, config.robot_params], sort_keys=True, default=str)
    fields_used = {k: getattr(config, k) for k in VIDEO_PRIOR_FIELDS}
    key = json.dumps([config.task, robot_key, fields_used, None if config.video else seed], sort_keys=True, default=str)
    hit = demos.get(world, key) if demos is not None else None
    if hit is not None:
        return hit
    if config.video is not None:
        folder = Path(config.video)
    else:
        cache = demos.recordings if demos is not None else RecordingCache()
        # one drawing process: trials already run one per core (the recording is the same either way); with the
        # segmentation, so that every detector (sim-truth too) can read the trial's recording
        human = HumanDemo(task=config.task, clutter=config.clutter, seed=seed, workers=1, labels=True)
        folder = cache.get(world, robot_key, human)
    extraction: dict[str, Any] = {
        "hand_detector": config.hand_detector,
        "hand_params": config.hand_detector_params,
        "object_detector": config.object_detector,
        "object_params": config.object_detector_params,
    }
    if config.prior == "video":
        from view_core.prior_extract import PriorExtractionConfig

        try:
            extraction["config"] = PriorExtractionConfig(**config.extraction_params)
        except ValueError as exc:
            raise ConfigError(f"LearnConfig.extraction_params: {exc}", key="extraction_params") from exc
    kind: VideoPriorKind = "video" if config.prior == "video" else "video-truth"
    demo = video_demonstration(
        folder,
        kind,
        task=config.task,
        robot_camera=world.camera,
        extraction=extraction,
        registry=registry,
    )
    if demos is not None:
        demos.put(world, key, (demo.scene, demo))
    return demo.scene, demo


def _camera_parts(config: LearnConfig, registry: Registry) -> tuple[ObjectDetector, CameraObserverConfig] | None:
    """The object detector and settings of ``observer = "camera"`` (None for "state"), created before any
    demonstration or recording so that a bad name or value fails at once.
    """
    if config.observer != "camera":
        return None
    try:
        settings = CameraObserverConfig(**config.observer_params)
    except ValueError as exc:
        raise ConfigError(f"LearnConfig.observer_params: {exc}", key="observer_params") from exc
    detector = registry.create("object_detectors", config.object_detector, **config.object_detector_params)
    return detector, settings


def _camera_observer(
    parts: tuple[ObjectDetector, CameraObserverConfig] | None, config: LearnConfig, world: Robot, prior: Prior
) -> CameraObserver | None:
    """The camera observer of the prior's tag, or None for ``observer = "state"``."""
    if parts is None:
        return None
    camera = world.camera
    if camera is None:
        raise ConfigError(f"observer 'camera': robot {config.robot!r} has no camera", key="observer")
    return CameraObserver(parts[0], camera, prior.obj.tag, parts[1])


def _full_plan(prefix: list[Plan], sub: Subtask, plan: Plan) -> tuple[Plan, int]:
    """Prepend the solved earlier subtasks to a subtask plan; returns the plan and the row where ``plan`` starts."""
    if not prefix:
        return Plan(positions_m=plan.positions_m, gripper=plan.gripper, index=plan.index + sub.offset), 0
    pos = [p.positions_m for p in prefix] + [plan.positions_m]
    grip = [p.gripper for p in prefix] + [plan.gripper]
    idx = [p.index for p in prefix] + [plan.index + sub.offset]
    start = sum(len(p) for p in prefix)
    return Plan(positions_m=np.concatenate(pos), gripper=np.concatenate(grip), index=np.concatenate(idx)), start


def run_trial(
    config: LearnConfig,
    seed: int,
    *,
    registry: Registry | None = None,
    robot: Robot | None = None,
    demos: DemoCache | None = None,
    on_rollout: Callable[[RolloutRecord], None] | None = None,
) -> TrialResult:
    """Learn ``config.task`` from one simulated demonstration. A passed ``robot`` is used (and left open).

    ``demos``: the caller's cache of demonstrations recorded on ``robot`` (see ``DemoCache``); without one the
    demonstration is recorded here. The result does not depend on it.
    """
    t0 = time.perf_counter()
    registry = registry or Registry()
    seq_scene, seq_demo, seq_noise, seq_object, seq_explore = np.random.SeedSequence(seed).spawn(5)
    rng_scene, rng_demo = np.random.default_rng(seq_scene), np.random.default_rng(seq_demo)
    rng_noise, rng_object = np.random.default_rng(seq_noise), np.random.default_rng(seq_object)
    compressor, residual = load_plugins(config, registry)
    camera_parts = _camera_parts(config, registry)
    own_robot = robot is None
    world: Robot = robot if robot is not None else registry.create("robots", config.robot, **config.robot_params)
    try:
        world.connect()
        scene, demo = _demonstration(world, config, seed, rng_scene, rng_demo, demos, registry)
        prior, _kept, camera_bias = prepare_prior(config, demo, compressor, residual, rng_noise, rng_object)
        subtasks = split_prior(prior)
        camera = world.camera
        reward = RewardModel(
            unit=config.reward_unit if camera is not None else "m",
            max_px=camera.diagonal_px / 2 if camera is not None else 400.0,
        )
        observer = _camera_observer(camera_parts, config, world, prior)
        object_start_m = prior.obj.positions_m[0]  # the object's estimate for choosing the rows to view
        seeds = seq_explore.spawn(len(subtasks))
        prefix: list[Plan] = []
        log: list[RolloutRecord] = []
        counts: dict[str, int] = dict.fromkeys(PHASES, 0)
        lost = 0
        explorer_done = True
        last_physics = (False, "no rollout ran")
        for k, sub in enumerate(subtasks):
            problem = ExplorationProblem(subtask=sub, workspace=world.workspace, reward_unit=reward.unit)
            explorer: Explorer = registry.create(
                "explorers", config.explorer, problem, registry=registry, seed=seeds[k], **config.explorer_params
            )
            while not explorer.done and len(log) < config.budget:
                phase = explorer.phase
                if phase not in PHASES:
                    raise PluginContractError(
                        f"explorer {config.explorer!r}.phase: expected one of {', '.join(PHASES)}, got {phase!r}"
                    )
                plan = explorer.ask()
                full, start = _full_plan(prefix, sub, plan)
                world.reset(seed=seed, scene=scene)
                rows = slice(start, start + len(plan))
                tr = time.perf_counter()
                occluded = 0
                if observer is not None:
                    views = observer.rows_to_view(full, world.home_position_m, object_start_m, world.workspace)
                    rollout = world.execute(full, waypoint_frames=views.tolist())
                    observation = observer.observe(rollout, full.gripper)
                    seen, occluded = observation.rollout, int(observation.occluded[rows].sum())
                else:
                    rollout = world.execute(full)
                    seen = observed(rollout, camera_bias)
                fb_full = reward.feedback(prior.obj, full, seen)
                fb = Feedback(
                    plan=plan,
                    rewards=fb_full.rewards[rows],
                    object_error_m=fb_full.object_error_m[rows],
                    holding=fb_full.holding[rows],
                    object_lost=seen.object_lost,  # what the camera says (the simulator decides it for "state")
                    rollout=seen,
                )
                explorer.tell(fb)
                last_physics = judge(demo.task, rollout) if k == len(subtasks) - 1 else (False, "earlier subtask")
                counts[phase] += 1
                lost += int(rollout.object_lost)
                g = sub.grasp_index + 1
                g_row = min(g, len(fb.holding) - 1)
                rec = RolloutRecord(
                    index=len(log),
                    subtask=k,
                    phase=phase,
                    rewards=[float(r) for r in fb.rewards],
                    score=float(np.mean(fb.rewards[1:])) if len(fb.rewards) > 1 else float(fb.rewards[0]),
                    positions_m=full.positions_m.tolist(),
                    holding_grasp=bool(fb.holding[g_row]),
                    physics_success=bool(last_physics[0]),
                    object_lost=bool(rollout.object_lost),
                    sim_steps=int(rollout.sim_steps),
                    wall_s=time.perf_counter() - tr,
                    holding_physics=bool(rollout.holding[rows][g_row]) if observer is not None else None,
                    occluded_rows=occluded,
                )
                log.append(rec)
                if on_rollout is not None:
                    on_rollout(rec)
            if not explorer.done:
                explorer_done = False
                break
            solution = explorer.solution
            if solution is None:
                raise PluginContractError(f"explorer {config.explorer!r} reported done without a solution")
            prefix.append(
                Plan(positions_m=solution.positions_m, gripper=solution.gripper, index=solution.index + sub.offset)
            )
        solved = np.concatenate([p.positions_m for p in prefix]).tolist() if explorer_done else None
        physics_ok, reason = last_physics
        return TrialResult(
            task=config.task,
            seed=seed,
            success=bool(explorer_done and physics_ok),
            rollouts=len(log),
            grasp_rollouts=counts["grasp"],
            task_rollouts=counts["task"],
            waypoints=len(prior),
            wall_s=time.perf_counter() - t0,
            explorer_done=explorer_done,
            physics_success=bool(physics_ok),
            physics_reason=reason,
            object_lost_rollouts=lost,
            prior_waypoints_m=prior.hand.positions_m.tolist(),
            solution_waypoints_m=solved,
            true_waypoints_m=demo.true_waypoints_m.tolist(),
            log=log,
        )
    finally:
        if own_robot:
            world.close()
