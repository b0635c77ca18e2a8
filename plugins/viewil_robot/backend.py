"""What the host drives: the ``Backend`` interface, and ``SimBackend``, a Robot plugin created through the registry.

A backend owns the arm (and its camera). The host calls it from one worker thread, one command at a time, after the
limits passed; only ``stop`` is called from other threads. ``execute`` gets a ``StopSignal``: when it is set (the
client vanished, the plan ran past its time) the backend stops the motion as soon as it can (a real arm: ``stopL``)
and raises ``MotionAbortedError``. The ``ur-rtde`` backend implements the same interface.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from view_core.errors import ConfigError
from view_core.interfaces import Robot
from view_core.model import Box, Camera, Plan, RolloutResult, Scene
from view_core.registry import Registry
from viewil_robot.config import SimBackendConfig
from viewil_robot.errors import MotionAbortedError

__all__ = ["Backend", "BackendState", "StopSignal", "SimBackend", "PACE_STEP_S"]

#: how often a paced simulated motion looks at its stop signal, seconds
PACE_STEP_S = 0.02


class StopSignal:
    """A one-shot, thread-safe stop request carrying why: ``code`` ("aborted" or "timeout") and ``reason``."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self._lock = threading.Lock()
        self.code = ""
        self.reason = ""

    def set(self, code: str, reason: str) -> bool:
        """Request the stop; False when it was already requested (the first reason stands)."""
        with self._lock:
            if self._event.is_set():
                return False
            self.code, self.reason = code, reason
            self._event.set()
            return True

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout_s: float) -> bool:
        return self._event.wait(timeout_s)

    def error(self) -> MotionAbortedError:
        return MotionAbortedError(self.reason, code=self.code or "aborted")


@dataclass(frozen=True, kw_only=True)
class BackendState:
    """faults: active faults (a protective stop, a lost connection); safety_mode: the controller's ("normal" ...)."""

    faults: tuple[str, ...] = ()
    safety_mode: str = "normal"


class Backend(ABC):
    """An arm behind the host. Positions are metres in the robot base frame."""

    #: what the host reports as its backend ("sim:pybullet-panda", "ur-rtde:192.168.1.10")
    name: str = ""

    @abstractmethod
    def connect(self) -> None:
        """Open the arm (idempotent)."""

    @abstractmethod
    def close(self) -> None:
        """Release it; safe twice."""

    @property
    @abstractmethod
    def workspace(self) -> Box:
        """Where the arm can go (the host reports this intersected with its limits' workspace)."""

    @property
    @abstractmethod
    def home_position_m(self) -> np.ndarray:
        """(3,) the TCP at home, metres."""

    @property
    @abstractmethod
    def camera(self) -> Camera | None:
        """The fixed scene camera, if any."""

    @abstractmethod
    def reset(self, *, seed: int | None, scene: Scene | None) -> None:
        """Arm home and the scene set up as far as the backend can (a simulation places the object)."""

    @abstractmethod
    def home(self) -> None:
        """Arm to home."""

    @abstractmethod
    def execute(
        self,
        plan: Plan,
        *,
        render: bool,
        waypoint_frames: bool | Sequence[int],
        speed_mps: float,
        accel_mps2: float,
        stop: StopSignal,
    ) -> RolloutResult:
        """Run ``plan`` (limits already checked) at ``speed_mps`` / ``accel_mps2``, with a video (``render``) and
        the camera's view at each waypoint (``waypoint_frames``) when asked; MotionAbortedError when ``stop`` is set
        before it ends.
        """

    @abstractmethod
    def stop(self) -> None:
        """Stop any motion now (called from another thread, with the execution's StopSignal already set)."""

    def state(self) -> BackendState:
        """Faults and safety mode now (a simulation has none)."""
        return BackendState()


class SimBackend(Backend):
    """A simulated robot (any Robot plugin, ``pybullet-panda`` by default) behind the host, created by name through
    the registry, so the whole zenoh path runs without hardware and gives the robot's own results bit for bit.

    The simulated robot runs each plan in one ``Robot.execute`` call, which has no hook between physics steps: a stop
    takes effect before the call, or, with ``pace_real_time``, during the wall-clock wait that follows it (checked
    every ``PACE_STEP_S``), after which the result is discarded and the arm sent home. The plan runs at the simulated
    robot's own speed (its ``speed_mps`` parameter, checked against the host's limit when the host starts); the
    requested speed and acceleration are checked by the host's limits but not applied.
    """

    def __init__(self, config: SimBackendConfig, *, registry: Registry | None = None) -> None:
        self.config = config
        registry = registry or Registry()
        parsed = registry.validate("robots", config.robot, config.robot_params, where="backend.robot_params")
        #: the simulated TCP speed, metres per second, when the robot declares one (``speed_mps``)
        self.speed_mps: float | None = getattr(parsed, "speed_mps", None)
        self._robot: Robot = registry.create("robots", config.robot, **config.robot_params)
        if not isinstance(self._robot, Robot):
            raise ConfigError(f"backend.robot: {config.robot!r} is not a Robot", key="robot")
        self.name = f"sim:{config.robot}"

    def connect(self) -> None:
        self._robot.connect()

    def close(self) -> None:
        self._robot.close()

    @property
    def workspace(self) -> Box:
        return self._robot.workspace

    @property
    def home_position_m(self) -> np.ndarray:
        return np.asarray(self._robot.home_position_m, dtype=np.float64)

    @property
    def camera(self) -> Camera | None:
        return self._robot.camera

    def reset(self, *, seed: int | None, scene: Scene | None) -> None:
        self._robot.reset(seed=seed, scene=scene)

    def home(self) -> None:
        self._robot.home()

    def execute(
        self,
        plan: Plan,
        *,
        render: bool,
        waypoint_frames: bool | Sequence[int],
        speed_mps: float,
        accel_mps2: float,
        stop: StopSignal,
    ) -> RolloutResult:
        if stop.is_set():
            raise stop.error()
        t0 = time.monotonic()
        result = self._robot.execute(plan, render=render, waypoint_frames=waypoint_frames)
        if self.config.pace_real_time:
            while (left := result.duration_s - (time.monotonic() - t0)) > 0:
                if stop.wait(min(PACE_STEP_S, left)):
                    break
        if stop.is_set():
            self._robot.home()
            raise stop.error()
        return result

    def stop(self) -> None:
        """Nothing to do here: ``execute`` watches the StopSignal itself."""
