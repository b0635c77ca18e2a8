"""The interfaces each plugin group implements, and the lifecycles the core enforces for them.

A plugin is a class registered under an entry-point group. The registry checks, when it loads one, that it
subclasses the group's base here or at least defines every abstract method of it (duck-typed third-party code).
Each base names its parameter model in ``Params`` (``view_core.params``); a plugin with parameters overrides it.
Optimizers, samplers, explorers and residuals are seeded on construction and own their ``numpy.random.Generator``.

Optimizers and explorers get concrete ``ask``/``tell`` here that enforce the order, the ask-after-done rule and the
type of what is told, then call the plugin's ``_ask``/``_tell`` (``view_core.asktell``). ``view_core.testing`` has a
conformance checker per group.
"""

from __future__ import annotations

import math
import numbers
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from view_core.arrays import as_array
from view_core.asktell import AskTell
from view_core.checks import Seed, seed_sequence
from view_core.errors import AskTellOrderError, ConfigError, PluginContractError, ShapeError
from view_core.model import (
    Box,
    Camera,
    Demonstration,
    Feedback,
    Phase,
    Plan,
    RewardUnit,
    RolloutResult,
    Scene,
    Subtask,
    TaskKind,
    Trajectory,
)
from view_core.params import NoParams, Params

if TYPE_CHECKING:
    from view_core.recording import Frame
    from view_core.registry import Registry

__all__ = [
    "Seed",
    "Configured",
    "Compressor",
    "Optimizer",
    "Sampler",
    "ExplorationProblem",
    "Explorer",
    "Robot",
    "Demonstrator",
    "HandDetection",
    "HandDetector",
    "ObjectDetection",
    "ObjectDetector",
    "detect_in_frame",
    "Residual",
    "GROUPS",
    "CONTEXT",
]


class Configured:
    """Plugins constructed from their parameters alone: ``cls(**params)`` validates them into ``self.params``."""

    Params: ClassVar[type[Params]] = NoParams

    def __init__(self, **params: Any) -> None:
        self.params = self.Params.parse(self, params)

    def __repr__(self) -> str:
        shown = ", ".join(f"{k}={v!r}" for k, v in self.params)
        return f"{type(self).__name__}({shown})"


class Compressor(Configured, ABC):
    """Chooses which samples of a dense trajectory to keep as waypoints. Constructed as ``cls(**params)``: the base
    validates them against ``Params`` into ``self.params``.
    """

    @abstractmethod
    def compress(self, trajectory: Trajectory) -> np.ndarray:
        """Return the kept sample indices: (K,) int64, strictly increasing, the first sample included."""


class Optimizer(AskTell, ABC):
    """A black-box maximiser on a box, spoken to with ask/tell.

    Constructed as ``cls(bounds: Box, *, seed: Seed, x0: ndarray | None = None, **params)``; a subclass calls
    ``super().__init__(bounds, seed=seed, x0=x0)`` and implements ``_ask`` (and ``_tell`` to learn). ``ask`` returns
    ``x0`` first when it is given (the prior's own point is tried first), then ``_ask()``'s points clipped into the
    bounds; ``tell`` takes the point the pending ask returned and a finite value, and keeps the best so far.
    """

    Params: ClassVar[type[Params]] = NoParams

    def __init__(self, bounds: Box, *, seed: Seed, x0: np.ndarray | None = None) -> None:
        owner = type(self).__name__
        if not isinstance(bounds, Box):
            raise ConfigError(f"{owner}.bounds: expected a view_core Box, got {type(bounds).__name__}")
        self._bounds = bounds
        self._seq = seed_sequence(seed, owner=owner)
        self._x0: np.ndarray | None = None
        if x0 is not None:
            x = as_array(f"{owner}.x0", x0, (bounds.dim,))
            if not bool(bounds.contains(x, tol=1e-9)):
                raise ShapeError(
                    f"{owner}.x0: {x.tolist()} lies outside the bounds [{bounds.lower.tolist()}, "
                    f"{bounds.upper.tolist()}]"
                )
            self._x0 = bounds.clip(x)
        self._n_told = 0
        self._best: tuple[np.ndarray, float] | None = None

    @property
    def bounds(self) -> Box:
        return self._bounds

    @property
    def seed_sequence(self) -> np.random.SeedSequence:
        """The optimizer's own seed; spawn children from it for the parts it creates."""
        return self._seq

    @property
    def n_told(self) -> int:
        return self._n_told

    @property
    def best(self) -> tuple[np.ndarray, float] | None:
        """(x, value) of the best point told so far, or None before the first tell."""
        return self._best

    @abstractmethod
    def _ask(self) -> np.ndarray:
        """The next point: (d,) float64 (clipped into the bounds by ``ask``)."""

    def _tell(self, x: np.ndarray, value: float) -> None:
        """Learn from a told point (the pending ask's, already checked); the default learns nothing."""

    def ask(self) -> np.ndarray:
        """Next point to evaluate: (d,) float64 inside the bounds."""
        self._begin_ask()
        owner = type(self).__name__
        if "_bounds" not in self.__dict__:
            raise PluginContractError(
                f"{owner}: Optimizer.__init__ was not called; call super().__init__(bounds, seed=seed, x0=x0)"
            )
        x = self._x0 if (self._x0 is not None and self._n_told == 0) else self._ask()
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self._bounds.dim,) or not bool(np.all(np.isfinite(x))):
            raise PluginContractError(
                f"{owner}._ask: expected a finite ({self._bounds.dim},) point, got {np.asarray(x).tolist()!r}"
            )
        x = np.array(self._bounds.clip(x), dtype=np.float64)
        self._hold(x)
        return x.copy()

    def tell(self, x: np.ndarray, value: float) -> None:
        """Report the value (to maximise) at the point the pending ask returned."""
        pending = self._peek_told()
        x = np.asarray(x, dtype=np.float64)
        if x.shape != pending.shape or not np.allclose(x, pending, rtol=0.0, atol=1e-9):
            raise self._mismatch("point", pending.tolist(), x.tolist())
        real = isinstance(value, numbers.Real) and not isinstance(value, bool)
        v = float(value) if real else math.nan
        if not math.isfinite(v):
            raise ShapeError(f"{type(self).__name__}.tell: value must be a finite number, got {value!r}")
        self._take_told()
        self._n_told += 1
        if self._best is None or v > self._best[1]:
            self._best = (pending.copy(), v)
        self._tell(pending, v)


class Sampler(ABC):
    """Picks the next high-level grasp region among the unvisited CVT centroids.

    Constructed as ``cls(*, seed: Seed, **params)``.
    """

    Params: ClassVar[type[Params]] = NoParams

    @abstractmethod
    def select(self, unvisited: np.ndarray, visited: np.ndarray) -> int:
        """unvisited: (U, d), visited: (V, d) with V >= 1 -> row of ``unvisited`` to try next."""


@dataclass(frozen=True, kw_only=True)
class ExplorationProblem:
    """What an explorer is given for one subtask.

    workspace: where waypoints may go (metres, base frame); reward_unit: "px" or "m", the unit of Feedback.rewards.
    """

    subtask: Subtask
    workspace: Box
    reward_unit: RewardUnit = "px"


class Explorer(AskTell, ABC):
    """Turns a subtask prior into plans and learns from each rollout's feedback.

    Constructed as ``cls(problem: ExplorationProblem, *, registry: Registry, seed: Seed, **params)``; a subclass
    calls ``super().__init__(problem, registry=registry, seed=seed)``, which keeps ``problem``, ``registry`` (to
    create the optimizers and samplers it is configured with, by name) and ``seed_sequence``. Plugins implement
    ``_ask``/``_tell``; ``ask`` refuses a second ask and an ask once ``done``, ``tell`` refuses a tell without an
    ask, feedback that is not a ``Feedback`` and feedback about another plan. Plans cover the subtask's rows only
    (``Plan.index`` are subtask rows); the learn loop prepends solved earlier subtasks. ``phase`` names what the
    next ask explores ("grasp" or "task"), for the rollout counts.
    """

    Params: ClassVar[type[Params]] = NoParams

    def __init__(self, problem: ExplorationProblem, *, registry: Registry, seed: Seed) -> None:
        owner = type(self).__name__
        if not isinstance(problem, ExplorationProblem):
            raise ConfigError(f"{owner}.problem: expected an ExplorationProblem, got {type(problem).__name__}")
        self.problem = problem
        self.registry = registry
        self.seed_sequence = seed_sequence(seed, owner=owner)

    @abstractmethod
    def _ask(self) -> Plan:
        """The next plan (the order and done checks have passed)."""

    @abstractmethod
    def _tell(self, feedback: Feedback) -> None:
        """Learn from the rollout of the pending plan (type and plan already checked)."""

    def ask(self) -> Plan:
        """The next plan to execute."""
        self._begin_ask()
        owner = type(self).__name__
        if self.done:
            raise AskTellOrderError(f"{owner}: ask() after the subtask was solved; read .solution")
        plan = self._ask()
        if not isinstance(plan, Plan):
            raise PluginContractError(f"{owner}._ask: expected a Plan, got {type(plan).__name__}")
        self._hold(plan)
        return plan

    def tell(self, feedback: Feedback) -> None:
        """What happened when the plan from the pending ask ran."""
        plan: Plan = self._peek_told()
        if not isinstance(feedback, Feedback):
            raise ShapeError(f"{type(self).__name__}.tell: expected a Feedback, got {type(feedback).__name__}")
        if not plan.same_as(feedback.plan):
            raise self._mismatch("plan", plan.positions_m.tolist(), feedback.plan.positions_m.tolist())
        self._take_told()
        self._tell(feedback)

    @property
    @abstractmethod
    def done(self) -> bool:
        """True once the explorer's own criteria say the subtask is solved."""

    @property
    @abstractmethod
    def phase(self) -> Phase:
        """What the next ask explores: "grasp" or "task"."""

    @property
    @abstractmethod
    def solution(self) -> Plan | None:
        """The plan that solved the subtask, once done (full subtask rows)."""


class Robot(ABC):
    """An arm that executes waypoint plans: a simulation, a remote arm over a network, or a real arm with a person
    who resets the scene. Lifecycle: ``connect()``, then ``reset``/``execute`` any number of times, ``close()``
    (safe twice). Use as a context manager. Constructed as ``cls(**params)``; construction does no I/O.
    """

    Params: ClassVar[type[Params]] = NoParams

    @abstractmethod
    def connect(self) -> None:
        """Open the physics client / network link / hardware. Idempotent."""

    @abstractmethod
    def reset(self, *, seed: int | None = None, scene: Scene | None = None) -> None:
        """Put the arm at home and the object where ``scene`` says (a real arm asks a person and waits)."""

    @abstractmethod
    def execute(
        self, plan: Plan, *, render: bool = False, waypoint_frames: bool | Sequence[int] = False
    ) -> RolloutResult:
        """Visit the plan's waypoints from home, at the robot's speed limit, and report what happened.

        render: a video of the execution in ``frames``; waypoint_frames: the camera's RGB-D view on arrival at each
        waypoint (True) or at the rows listed, in ``view_rows`` / ``waypoint_rgb`` / ``waypoint_depth_m`` (what
        ``observer = "camera"`` reads), with each grasp
        checked: the closed hand rises a few centimetres before the grasp row is sampled, so the view shows whether
        the object came with it.
        """

    @abstractmethod
    def home(self) -> None:
        """Move the arm to its home pose without touching the scene setup."""

    @abstractmethod
    def close(self) -> None:
        """Release everything. Safe to call twice."""

    @property
    @abstractmethod
    def camera(self) -> Camera | None:
        """The fixed camera that observes the scene, if any."""

    @property
    @abstractmethod
    def home_position_m(self) -> np.ndarray:
        """(3,) the end effector's home position, metres."""

    @property
    @abstractmethod
    def workspace(self) -> Box:
        """Where waypoints may be sent (metres, base frame)."""

    def __enter__(self) -> Robot:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Demonstrator(ABC):
    """A robot that can also record scripted ("teleoperated") demonstrations: the simulated worlds."""

    @abstractmethod
    def sample_scene(self, task: TaskKind, rng: np.random.Generator) -> Scene:
        """A random scene for ``task``, drawn from ``rng`` (uniform over the reachable table)."""

    @abstractmethod
    def demonstrate(self, task: TaskKind, scene: Scene, rng: np.random.Generator) -> Demonstration:
        """Record one demonstration of ``task`` in ``scene`` (goals drawn from ``rng``)."""


@dataclass(frozen=True, kw_only=True)
class HandDetection:
    """box_px: (4,) x0, y0, x1, y1; wrist_px: (2,); contact: the hand touches an object."""

    box_px: np.ndarray
    wrist_px: np.ndarray
    contact: bool
    score: float


class HandDetector(Configured, ABC):
    """Finds the demonstrator's hand (wrist point and contact state) in an RGB frame. Constructed as
    ``cls(**params)``.

    Prior extraction calls ``detect_frame`` with a recording's ``Frame`` (or a crop of one); by default it is
    ``detect(frame.rgb)``. A detector that needs more of the frame (the simulator's segmentation) overrides it.
    """

    Params: ClassVar[type[Params]] = NoParams

    @abstractmethod
    def detect(self, rgb: np.ndarray) -> HandDetection | None:
        """rgb: (H, W, 3) uint8 -> the most confident hand, or None."""

    def detect_frame(self, frame: Frame) -> HandDetection | None:
        """The most confident hand in ``frame`` (``view_core.recording.Frame``), or None: ``detect(frame.rgb)``."""
        return self.detect(frame.rgb)


@dataclass(frozen=True, kw_only=True)
class ObjectDetection:
    """tag: class label; box_px: (4,) x0, y0, x1, y1; mask: (H, W) bool, the object's pixels, or None;
    centroid_px: (2,) (u, v) of those pixels, or None (detectors that give only a box leave both None).
    """

    tag: str
    box_px: np.ndarray
    score: float
    mask: np.ndarray | None = None
    centroid_px: np.ndarray | None = None


class ObjectDetector(Configured, ABC):
    """Finds labelled objects in an RGB frame. Constructed as ``cls(**params)`` (see ``Configured``).

    Prior extraction calls ``detect_frame`` (a recording's ``Frame`` or a crop of one); by default it is
    ``detect(frame.rgb)``, overridden by a detector that needs more of the frame (as ``HandDetector``'s).
    """

    @abstractmethod
    def detect(self, rgb: np.ndarray) -> list[ObjectDetection]:
        """rgb: (H, W, 3) uint8 -> detections, most confident first."""

    def detect_frame(self, frame: Frame) -> list[ObjectDetection]:
        """The detections in ``frame`` (``view_core.recording.Frame``), most confident first: ``detect(frame.rgb)``."""
        return self.detect(frame.rgb)


def detect_in_frame(detector: Any, frame: Frame) -> Any:
    """``detector.detect_frame(frame)``, or ``detector.detect(frame.rgb)`` for a duck-typed detector that implements
    only the abstract ``detect`` (the registry accepts those): how callers run any registered detector on a frame.
    """
    method = getattr(detector, "detect_frame", None)
    return method(frame) if callable(method) else detector.detect(frame.rgb)


class Residual(ABC):
    """Learns the systematic error of prior extraction from solved tasks and corrects the next prior.

    Constructed as ``cls(*, seed: Seed, **params)``.
    """

    Params: ClassVar[type[Params]] = NoParams

    @abstractmethod
    def fit(self, priors_m: np.ndarray, solved_m: np.ndarray) -> dict[str, Any]:
        """priors_m, solved_m: (N, 3) paired waypoints, metres. Returns training statistics."""

    @abstractmethod
    def predict(self, waypoints_m: np.ndarray) -> np.ndarray:
        """waypoints_m: (N, 3) -> eta: (N, 3), the correction to add."""

    @abstractmethod
    def save(self, path: str | Path) -> None:
        """Write the trained model to ``path``."""

    @classmethod
    @abstractmethod
    def load(cls, path: str | Path) -> Residual:
        """Read a model written by ``save``."""


#: entry-point group suffix -> the interface its plugins implement ("compressors" is group "viewil.compressors")
GROUPS: dict[str, type] = {
    "compressors": Compressor,
    "samplers": Sampler,
    "optimizers": Optimizer,
    "explorers": Explorer,
    "robots": Robot,
    "hand_detectors": HandDetector,
    "object_detectors": ObjectDetector,
    "residuals": Residual,
}

#: entry-point group suffix -> the constructor arguments that are context, not parameters (``Params`` covers the rest)
CONTEXT: dict[str, tuple[str, ...]] = {
    "compressors": (),
    "samplers": ("seed",),
    "optimizers": ("bounds", "seed", "x0"),
    "explorers": ("problem", "registry", "seed"),
    "robots": (),
    "hand_detectors": (),
    "object_detectors": (),
    "residuals": ("seed",),
}
