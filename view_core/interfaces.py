"""The interfaces each plugin group implements.

A plugin is a class registered under an entry-point group. The registry checks, when it loads one, that it
subclasses the group's base here or at least defines every abstract method of it (duck-typed third-party code).
Optimizers, samplers and explorers are seeded on construction and own their ``numpy.random.Generator``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from view_core.model import (
    Box,
    Camera,
    Demonstration,
    Feedback,
    Plan,
    RolloutResult,
    Scene,
    Subtask,
    TaskKind,
    Trajectory,
)

if TYPE_CHECKING:
    pass

__all__ = [
    "Seed",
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
    "Residual",
    "GROUPS",
]

Seed = int | np.random.SeedSequence


class Compressor(ABC):
    """Chooses which samples of a dense trajectory to keep as waypoints."""

    @abstractmethod
    def compress(self, trajectory: Trajectory) -> np.ndarray:
        """Return the kept sample indices: (K,) int64, strictly increasing, the first sample included."""


class Optimizer(ABC):
    """A black-box maximiser on a box, spoken to with ask/tell.

    Constructed as ``cls(bounds: Box, *, seed: Seed, x0: ndarray | None = None, **params)``; when ``x0`` is given
    the first ask returns it (the prior's own point is tried first). ``tell`` must follow an ``ask`` with the
    point that ask returned; anything else raises AskTellOrderError.
    """

    @abstractmethod
    def ask(self) -> np.ndarray:
        """Next point to evaluate: (d,) float64 inside the bounds."""

    @abstractmethod
    def tell(self, x: np.ndarray, value: float) -> None:
        """Report the value (to maximise) at the point the pending ask returned."""


class Sampler(ABC):
    """Picks the next high-level grasp region among the unvisited CVT centroids.

    Constructed as ``cls(*, seed: Seed, **params)``.
    """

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
    reward_unit: str = "px"


class Explorer(ABC):
    """Turns a subtask prior into plans and learns from each rollout's feedback.

    Constructed as ``cls(problem: ExplorationProblem, *, registry: Registry, seed: Seed, **params)``.
    Plans cover the subtask's rows only (``Plan.index`` are subtask rows); the learn loop prepends solved earlier
    subtasks. ``phase`` names what the next ask explores ("grasp" or "task"), for the rollout counts.
    """

    @abstractmethod
    def ask(self) -> Plan:
        """The next plan to execute."""

    @abstractmethod
    def tell(self, feedback: Feedback) -> None:
        """What happened when the plan from the pending ask ran."""

    @property
    @abstractmethod
    def done(self) -> bool:
        """True once the explorer's own criteria say the subtask is solved."""

    @property
    @abstractmethod
    def phase(self) -> str:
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

    @abstractmethod
    def connect(self) -> None:
        """Open the physics client / network link / hardware. Idempotent."""

    @abstractmethod
    def reset(self, *, seed: int | None = None, scene: Scene | None = None) -> None:
        """Put the arm at home and the object where ``scene`` says (a real arm asks a person and waits)."""

    @abstractmethod
    def execute(self, plan: Plan, *, render: bool = False) -> RolloutResult:
        """Visit the plan's waypoints from home, at the robot's speed limit, and report what happened."""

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


class HandDetector(ABC):
    """Finds the demonstrator's hand (wrist point and contact state) in an RGB frame."""

    @abstractmethod
    def detect(self, rgb: np.ndarray) -> HandDetection | None:
        """rgb: (H, W, 3) uint8 -> the most confident hand, or None."""


@dataclass(frozen=True, kw_only=True)
class ObjectDetection:
    """tag: class label; box_px: (4,) x0, y0, x1, y1."""

    tag: str
    box_px: np.ndarray
    score: float


class ObjectDetector(ABC):
    """Finds labelled objects in an RGB frame."""

    @abstractmethod
    def detect(self, rgb: np.ndarray) -> list[ObjectDetection]:
        """rgb: (H, W, 3) uint8 -> detections, most confident first."""


class Residual(ABC):
    """Learns the systematic error of prior extraction from solved tasks and corrects the next prior.

    Constructed as ``cls(*, seed: Seed, **params)``.
    """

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
