"""What runs one trial end to end inside a worker process: the serial backend's loop, or one Ray actor.

A worker owns one robot (created from the registry by ``robot_factory`` and reused across trials with the same robot
configuration; dropped and rebuilt after any failed trial, so one crash cannot poison the next trial) and calls the
trial function, an importable ``"module:function"`` reference (default ``view_core.learn:run_trial``) with the
signature ``fn(config, seed, *, registry, robot, demos) -> TrialResult`` (``robot`` and ``demos`` are left out when
there is no factory). ``demos`` is the worker's ``DemoCache``: it lives as long as the worker, so each demonstration
is recorded once on its robot however many variants replay it. A trial function may also return a dict with
``TrialResult``'s fields (``TrialResult.to_dict()``).
It never raises for a failing trial: it returns a ``TrialAttempt`` carrying the error, and the backend decides to
retry.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import signal
import socket
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

from view_core.config import LearnConfig
from view_core.errors import ConfigError, ShapeError
from view_core.interfaces import Robot
from view_core.learn import DemoCache, TrialResult
from view_core.registry import Registry

__all__ = [
    "TrialWorker",
    "TrialAttempt",
    "WorkerInfo",
    "TrialTimeout",
    "resolve",
    "registry_robot",
    "DEFAULT_TRIAL_FN",
    "DEFAULT_ROBOT_FACTORY",
]

DEFAULT_TRIAL_FN = "view_core.learn:run_trial"
DEFAULT_ROBOT_FACTORY = "view_core.campaign.worker:registry_robot"
_MAX_ERROR_CHARS = 4000


@dataclass(frozen=True, kw_only=True)
class WorkerInfo:
    """Where a worker runs (the Ray backend's readiness ping). node: the Ray node id, or the host name."""

    node: str
    pid: int
    host: str


@dataclass(frozen=True, kw_only=True)
class TrialAttempt:
    """One attempt at one trial, as the worker that ran it reports it: the result, or the error text.

    error: the exception on the first line, then the traceback's tail; node / pid: where it ran; wall_s: how long.
    """

    key: str
    node: str
    pid: int
    wall_s: float
    result: TrialResult | None = None
    error: str | None = None

    def __post_init__(self) -> None:
        if (self.result is None) == (self.error is None):
            raise ShapeError(f"TrialAttempt {self.key!r}: expected a result or an error, not both or neither")

    @property
    def ok(self) -> bool:
        return self.result is not None


class TrialTimeout(TimeoutError):
    """A trial ran past its per-trial limit (raised inside the trial by the serial backend's alarm)."""


def resolve(ref: str) -> Callable[..., Any]:
    """'package.module:attribute' -> the attribute; ConfigError naming the reference when it cannot be imported."""
    module_name, sep, attr = ref.partition(":")
    if not sep or not module_name or not attr:
        raise ConfigError(f"expected 'module:function', got {ref!r}", key="trial_fn")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"cannot import {module_name!r} (from {ref!r}): {exc}", key="trial_fn") from exc
    try:
        obj = getattr(module, attr)
    except AttributeError as exc:
        raise ConfigError(f"module {module_name!r} has no attribute {attr!r}", key="trial_fn") from exc
    if not callable(obj):
        raise ConfigError(f"{ref!r} is not callable", key="trial_fn")
    return obj


def registry_robot(config: LearnConfig, registry: Registry) -> Robot:
    """The default robot factory: the registry's robot plugin named by the config."""
    robot: Robot = registry.create("robots", config.robot, **config.robot_params)
    return robot


def _error_text(exc: BaseException) -> str:
    """The exception on the first line (what tables show), then the traceback's tail."""
    trace = "".join(traceback.format_exception(exc)).strip()
    return f"{type(exc).__name__}: {exc}\n{trace[-_MAX_ERROR_CHARS:]}"


def _as_result(result: Any) -> TrialResult:
    """The trial function's return value as a TrialResult (a dict of its fields is converted)."""
    if isinstance(result, TrialResult):
        return result
    if isinstance(result, Mapping):
        return TrialResult.from_dict(result)
    raise ShapeError(f"trial function returned {type(result).__name__}; expected a TrialResult or a dict")


class TrialWorker:
    """Runs trials one at a time in this process.

    trial_fn, robot_factory: importable references (``robot_factory=None``: the trial function gets no robot);
    cache_dir: where shipped artifacts (e.g. a trained residual) are materialised, default a per-user temp folder.
    """

    def __init__(
        self,
        trial_fn: str = DEFAULT_TRIAL_FN,
        robot_factory: str | None = DEFAULT_ROBOT_FACTORY,
        *,
        cache_dir: str | None = None,
    ) -> None:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        self._trial_fn_ref = trial_fn
        self._robot_factory_ref = robot_factory
        self._trial_fn: Callable[..., Any] | None = None
        self._robot_factory: Callable[..., Robot] | None = None
        self._registry: Registry | None = None
        self._robot: Robot | None = None
        self._robot_key: str | None = None
        self._cache = Path(cache_dir or Path(tempfile.gettempdir()) / f"viewil-artifacts-{os.getuid()}")
        self.demos = DemoCache()
        self.robots_created = 0

    def info(self) -> WorkerInfo:
        """Where this worker runs (the Ray backend's readiness ping)."""
        return WorkerInfo(node=self.node_name(), pid=os.getpid(), host=socket.gethostname())

    def node_name(self) -> str:
        return socket.gethostname()

    # robot -------------------------------------------------------------------------------------------------------
    def _robot_for(self, config: LearnConfig) -> Robot | None:
        if self._robot_factory_ref is None:
            return None
        key = json.dumps([config.robot, config.robot_params], sort_keys=True)
        if self._robot is not None and key == self._robot_key:
            return self._robot
        self.drop_robot()
        if self._robot_factory is None:
            self._robot_factory = resolve(self._robot_factory_ref)
        self._robot = self._robot_factory(config, self.registry)
        self._robot_key = key
        self.robots_created += 1
        return self._robot

    def drop_robot(self) -> None:
        robot, self._robot, self._robot_key = self._robot, None, None
        if robot is not None:
            try:
                robot.close()
            except Exception:
                pass

    @property
    def registry(self) -> Registry:
        if self._registry is None:
            self._registry = Registry()
        return self._registry

    # artifacts ---------------------------------------------------------------------------------------------------
    def _materialise(self, config: LearnConfig, artifacts: dict[str, bytes] | None) -> LearnConfig:
        """Point the config at a local copy of a shipped artifact (a worker on another node lacks the file)."""
        if not artifacts or config.residual_path is None or config.residual_path not in artifacts:
            return config
        blob = artifacts[config.residual_path]
        digest = hashlib.sha256(blob).hexdigest()[:16]
        local = self._cache / f"{digest}-{Path(config.residual_path).name}"
        if not local.exists():
            self._cache.mkdir(parents=True, exist_ok=True)
            tmp = local.with_suffix(local.suffix + f".{os.getpid()}.tmp")
            tmp.write_bytes(blob)
            os.replace(tmp, local)
        return config.model_copy(update={"residual_path": str(local)})

    # trials ------------------------------------------------------------------------------------------------------
    def run(
        self,
        key: str,
        config_json: dict[str, Any],
        seed: int,
        artifacts: dict[str, bytes] | None = None,
        timeout_s: float | None = None,
    ) -> TrialAttempt:
        """One attempt at one trial: its result, or the error it raised (never raises itself)."""
        t0 = time.perf_counter()
        node, pid = self.node_name(), os.getpid()
        try:
            with _alarm(timeout_s):
                config = self._materialise(LearnConfig.model_validate(config_json), artifacts)
                if self._trial_fn is None:
                    self._trial_fn = resolve(self._trial_fn_ref)
                robot = self._robot_for(config)
                kwargs: dict[str, Any] = {"registry": self.registry}
                if robot is not None:
                    kwargs.update(robot=robot, demos=self.demos)
                result = _as_result(self._trial_fn(config, seed, **kwargs))
        except Exception as exc:
            self.drop_robot()
            return TrialAttempt(key=key, node=node, pid=pid, wall_s=time.perf_counter() - t0, error=_error_text(exc))
        return TrialAttempt(key=key, node=node, pid=pid, wall_s=time.perf_counter() - t0, result=result)

    def close(self) -> None:
        self.drop_robot()


class _alarm:
    """Raise TrialTimeout inside the block after ``timeout_s`` (main thread on POSIX only; else no limit)."""

    def __init__(self, timeout_s: float | None) -> None:
        self.active = (
            timeout_s is not None
            and hasattr(signal, "setitimer")
            and threading.current_thread() is threading.main_thread()
        )
        self.timeout_s = timeout_s
        self._old: Any = None

    def _fire(self, signum: int, frame: FrameType | None) -> None:
        raise TrialTimeout(f"trial timed out after {self.timeout_s:g} s")

    def __enter__(self) -> None:
        if self.active:
            self._old = signal.signal(signal.SIGALRM, self._fire)
            signal.setitimer(signal.ITIMER_REAL, float(self.timeout_s or 0))

    def __exit__(self, *exc: object) -> None:
        if self.active:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._old)
