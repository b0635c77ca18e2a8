"""Backends that run planned trials: in this process (``serial``) or on Ray actors (``ray``).

Both share one retry policy: an attempt that raises, hangs past ``timeout_s`` or kills its worker is retried (on
another actor where there is one) up to ``retries`` times, then recorded failed with every attempt's error. Results
are handed to ``emit`` as they finish, in completion order; the driver writes them to the store.

Ray backend: with no ``address`` it starts an embedded local Ray instance (no dashboard, ``num_cpus`` = this machine's
CPUs, its temp dir under the run folder — or, when that path is too long for Ray's unix sockets (107 bytes), under
``$TMPDIR/viewil-ray-<hash of the run folder>``); with ``address`` it joins that cluster; when Ray is already
initialised in this process it uses that instance and leaves it running. ``workers`` actors (default: the cluster's
CPUs) each ask for ``min(1, CPUs / workers)`` CPUs, so more actors than cores share them rather than wait forever,
and are spread over the nodes. An actor is only given a trial once it has answered a readiness ping, so an actor
waiting for resources (say, after its node died) never burns a trial's timeout; a dead or killed actor is replaced.
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
import time
from abc import ABC, abstractmethod
from collections import defaultdict, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from view_core.campaign.grid import PlannedTrial
from view_core.campaign.store import TrialRecord
from view_core.campaign.worker import (
    DEFAULT_ROBOT_FACTORY,
    DEFAULT_TRIAL_FN,
    TrialAttempt,
    TrialWorker,
    WorkerInfo,
    resolve,
)
from view_core.errors import ConfigError, ViewilError

__all__ = ["Batch", "RetryPolicy", "Backend", "SerialBackend", "RayBackend", "CampaignError", "ray_temp_dir"]

Emit = Callable[[PlannedTrial, TrialRecord], None]
OnRunning = Callable[[int], None]

#: Ray creates sockets like <temp_dir>/session_2026-01-01_00-00-00_000000_1234567/sockets/plasma_store
_RAY_SOCKET_SUFFIX = 72
_UNIX_PATH_MAX = 107


class CampaignError(ViewilError, RuntimeError):
    """The campaign cannot go on (no worker can start, a stage has nothing to learn from, ...)."""


@dataclass(frozen=True, kw_only=True)
class RetryPolicy:
    timeout_s: float = 1800.0
    retries: int = 2


@dataclass(frozen=True)
class Batch:
    """One ``Backend.run``: the trials, the retry policy, where records go (``emit``), the running count's observer
    (``on_running``) and the artifacts (residual models) the trials need, by name.
    """

    trials: Sequence[PlannedTrial]
    policy: RetryPolicy
    emit: Emit
    on_running: OnRunning | None = None
    artifacts: dict[str, bytes] | None = None


def ray_temp_dir(run_dir: str | Path) -> Path:
    """``<run_dir>/ray`` when Ray's socket paths under it fit the unix limit, else a short per-run-folder path."""
    candidate = Path(run_dir).resolve() / "ray"
    if len(str(candidate)) + _RAY_SOCKET_SUFFIX <= _UNIX_PATH_MAX:
        return candidate
    tag = hashlib.sha1(str(candidate).encode()).hexdigest()[:8]
    return Path(tempfile.gettempdir()) / f"viewil-ray-{tag}"


def _attempt_error(attempt: int, where: str, error: str) -> str:
    return f"attempt {attempt} ({where}): {error}"


def _done(out: TrialAttempt, attempts: int) -> TrialRecord:
    return TrialRecord(
        status="done",
        result=out.result,
        error=None,
        attempts=attempts,
        node=out.node,
        worker_pid=out.pid,
        wall_s=out.wall_s,
    )


def _failed(trial: PlannedTrial, errors: list[str], attempts: int) -> TrialRecord:
    # the first line of each attempt's error up front (what a table shows), then the last attempt in full
    heads = "; ".join(e.splitlines()[0] for e in errors)
    return TrialRecord(
        status="failed", result=None, error=f"{heads}\n--- last attempt ---\n{errors[-1]}", attempts=attempts
    )


class Backend(ABC):
    """Runs trials; a context manager so a pool of workers outlives one stage of a campaign."""

    name: str = "?"

    @property
    @abstractmethod
    def workers(self) -> int:
        """How many trials run at once."""

    @property
    def address(self) -> str | None:
        return None

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @abstractmethod
    def close(self) -> None:
        """Release workers. Safe to call twice."""

    @abstractmethod
    def run(self, batch: Batch) -> None:
        """Run every trial of the batch to a record (done or failed) and ``emit`` each as it finishes."""


class SerialBackend(Backend):
    """One worker in this process, for debugging and determinism checks.

    The per-trial timeout is enforced with SIGALRM when running on the main thread (it interrupts Python code; a
    C call that never returns cannot be interrupted in-process — use the Ray backend for that).
    """

    name = "serial"

    def __init__(self, *, trial_fn: str = DEFAULT_TRIAL_FN, robot_factory: str | None = DEFAULT_ROBOT_FACTORY) -> None:
        resolve(trial_fn)  # fail before the campaign starts, not in its first trial
        self.trial_fn = trial_fn
        self._worker = TrialWorker(trial_fn, robot_factory)

    @property
    def workers(self) -> int:
        return 1

    @property
    def worker(self) -> TrialWorker:
        return self._worker

    def close(self) -> None:
        self._worker.close()

    def run(self, batch: Batch) -> None:
        trials, policy, emit, on_running = batch.trials, batch.policy, batch.emit, batch.on_running
        info = self._worker.info()
        where = f"{info.host} pid {info.pid}"
        for trial in trials:
            errors: list[str] = []
            if on_running:
                on_running(1)
            for attempt in range(1, policy.retries + 2):
                out = self._worker.run(
                    trial.key, trial.config.model_dump(mode="json"), trial.seed, timeout_s=policy.timeout_s
                )
                if out.result is not None:
                    emit(trial, _done(out, attempt))
                    break
                errors.append(_attempt_error(attempt, where, out.error or "?"))
            else:
                emit(trial, _failed(trial, errors, policy.retries + 1))
            if on_running:
                on_running(0)


class RayTrialWorker(TrialWorker):
    """A TrialWorker that names its Ray node (the class Ray actors are made of)."""

    def node_name(self) -> str:
        import ray

        return str(ray.get_runtime_context().get_node_id())


@dataclass
class _Slot:
    id: int
    actor: Any
    ready_ref: Any | None
    created: float
    ready: bool = False
    busy: bool = False
    where: str = "starting"


@dataclass
class _Flight:
    trial: PlannedTrial
    slot: _Slot
    attempt: int
    started: float


@dataclass
class _Book:
    """Per-trial attempt bookkeeping."""

    attempts: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    tried_on: dict[str, set[int]] = field(default_factory=lambda: defaultdict(set))
    errors: dict[str, list[str]] = field(default_factory=lambda: defaultdict(list))


class RayBackend(Backend):
    """Trials on a pool of Ray actors, each owning one simulated world.

    workers: actors (default: the cluster's CPU count); address: an existing cluster to join ("auto" or
    "ray://host:10001"), None for an embedded local instance; temp_dir: the local instance's temp dir (see
    ``ray_temp_dir``); num_cpus: CPUs the local instance may use (default: all); runtime_env: merged into the job's
    runtime env (``OMP_NUM_THREADS=1`` is always set); poll_s: how often timeouts are checked; startup_timeout_s:
    how long to wait with trials left and no actor ready before giving up.
    """

    name = "ray"

    def __init__(
        self,
        *,
        workers: int | None = None,
        address: str | None = None,
        temp_dir: str | Path | None = None,
        num_cpus: int | None = None,
        trial_fn: str = DEFAULT_TRIAL_FN,
        robot_factory: str | None = DEFAULT_ROBOT_FACTORY,
        runtime_env: dict[str, Any] | None = None,
        poll_s: float = 0.5,
        startup_timeout_s: float = 300.0,
    ) -> None:
        if workers is not None and workers < 1:
            raise ConfigError(f"RayBackend.workers: expected >= 1, got {workers}", key="workers")
        resolve(trial_fn)
        self.trial_fn = trial_fn
        self.robot_factory = robot_factory
        self._requested = workers
        self._address = address
        self._temp_dir = None if temp_dir is None else Path(temp_dir)
        self._num_cpus = num_cpus
        self._runtime_env = dict(runtime_env or {})
        self.poll_s = poll_s
        self.startup_timeout_s = startup_timeout_s
        self._owns_ray = False
        self._started = False
        self._slots: dict[int, _Slot] = {}
        self._next_id = 0
        self._cpus_per_actor = 1.0
        self._n = 0
        self._actor_cls: Any = None
        self.replaced = 0

    @property
    def workers(self) -> int:
        return self._n or (self._requested or 0)

    @property
    def address(self) -> str | None:
        return self._address

    # lifecycle ---------------------------------------------------------------------------------------------------
    def _start(self) -> None:
        if self._started:
            return
        import ray

        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
            env = dict(self._runtime_env)
            if self._address is not None:
                # remote nodes do not inherit this process's environment; a local instance does, for free (a job
                # runtime_env makes every local worker start through the runtime-env agent: ~3x slower actor starts)
                env["env_vars"] = {"OMP_NUM_THREADS": "1", **env.get("env_vars", {})}
            if env:
                kwargs["runtime_env"] = env
            if self._address is None:
                os.environ.setdefault("OMP_NUM_THREADS", "1")
                kwargs.update(num_cpus=self._num_cpus or os.cpu_count() or 1, include_dashboard=False)
                if self._temp_dir is not None:
                    self._temp_dir.mkdir(parents=True, exist_ok=True)
                    kwargs["_temp_dir"] = str(self._temp_dir)
            else:
                kwargs["address"] = self._address
            ray.init(**kwargs)
            self._owns_ray = True
        cpus = float(ray.cluster_resources().get("CPU", 1.0))
        self._n = self._requested or max(1, int(cpus))
        # Ray resources have 1e-4 precision; round down so n actors always fit
        self._cpus_per_actor = max(0.0001, int(min(1.0, cpus / self._n) * 10000) / 10000)
        self._started = True
        for _ in range(self._n):
            self._spawn()

    def _spawn(self) -> _Slot:
        import ray

        if self._actor_cls is None:
            self._actor_cls = ray.remote(RayTrialWorker)
        actor = self._actor_cls.options(
            num_cpus=self._cpus_per_actor, max_restarts=0, max_task_retries=0, scheduling_strategy="SPREAD"
        ).remote(self.trial_fn, self.robot_factory)
        slot = _Slot(id=self._next_id, actor=actor, ready_ref=actor.info.remote(), created=time.monotonic())
        self._next_id += 1
        self._slots[slot.id] = slot
        return slot

    def _drop(self, slot: _Slot, *, replace: bool) -> None:
        import ray

        self._slots.pop(slot.id, None)
        try:
            ray.kill(slot.actor, no_restart=True)
        except Exception:
            pass
        if replace:
            self.replaced += 1
            self._spawn()

    def close(self) -> None:
        if not self._started:
            return
        import ray

        for slot in list(self._slots.values()):
            self._drop(slot, replace=False)
        self._started = False
        if self._owns_ray:
            ray.shutdown()
            self._owns_ray = False

    # the loop ----------------------------------------------------------------------------------------------------
    def run(self, batch: Batch) -> None:
        trials, policy, emit, on_running, artifacts = (
            batch.trials,
            batch.policy,
            batch.emit,
            batch.on_running,
            batch.artifacts,
        )
        if not trials:
            return
        self._start()
        import ray
        from ray.exceptions import RayError

        artifacts_ref = ray.put(artifacts) if artifacts else None
        queue: deque[PlannedTrial] = deque(trials)
        inflight: dict[Any, _Flight] = {}
        book = _Book()
        starved_since: float | None = None
        start_failures = 0
        last_start_error = ""
        finished: list[tuple[PlannedTrial, TrialRecord]] = []

        def fail(flight: _Flight, error: str) -> None:
            key = flight.trial.key
            book.tried_on[key].add(flight.slot.id)
            book.errors[key].append(_attempt_error(flight.attempt, flight.slot.where, error))
            if book.attempts[key] <= policy.retries:
                queue.appendleft(flight.trial)  # retried first, on another actor where possible
            else:
                finished.append((flight.trial, _failed(flight.trial, book.errors[key], book.attempts[key])))

        def dispatch() -> None:
            for slot in list(self._slots.values()):
                if not queue:
                    return
                if not slot.ready or slot.busy:
                    continue
                pick = next((i for i, t in enumerate(queue) if slot.id not in book.tried_on[t.key]), None)
                if pick is None:
                    # everything left already failed here: leave it to a ready actor that has not tried it, if any
                    tried = book.tried_on[queue[0].key]
                    if any(s.id != slot.id and s.ready and s.id not in tried for s in self._slots.values()):
                        continue
                    pick = 0
                trial = queue[pick]
                del queue[pick]
                book.attempts[trial.key] += 1
                ref = slot.actor.run.remote(trial.key, trial.config.model_dump(mode="json"), trial.seed, artifacts_ref)
                slot.busy = True
                inflight[ref] = _Flight(trial, slot, book.attempts[trial.key], time.monotonic())

        while queue or inflight:
            dispatch()
            if on_running:
                on_running(len(inflight))
            for trial, record in finished:
                emit(trial, record)
            finished.clear()
            pings = {s.ready_ref: s for s in self._slots.values() if s.ready_ref is not None}
            waitables = list(inflight) + list(pings)
            if not waitables:  # no actor at all (cannot happen while drops replace; kept as a guard)
                while len(self._slots) < self._n:
                    self._spawn()
                continue
            ready, _ = ray.wait(waitables, num_returns=1, timeout=self.poll_s)
            for ref in ready:
                flight = inflight.pop(ref, None)
                if flight is None:  # a readiness ping
                    slot = pings[ref]
                    slot.ready_ref = None
                    try:
                        info: WorkerInfo = ray.get(ref)
                    except RayError as exc:
                        start_failures += 1
                        last_start_error = str(exc).splitlines()[0]
                        if start_failures > 3 * self._n:
                            raise CampaignError(f"Ray workers fail to start: {last_start_error}") from exc
                        self._drop(slot, replace=True)
                        continue
                    slot.ready = True
                    slot.where = f"node {info.node[:8]} pid {info.pid}"
                    start_failures = 0
                    continue
                flight.slot.busy = False
                try:
                    out: TrialAttempt = ray.get(ref)
                except RayError as exc:  # the actor or its node died: replace it, retry the trial elsewhere
                    self._drop(flight.slot, replace=True)
                    fail(flight, f"worker lost: {type(exc).__name__}: {str(exc).splitlines()[0]}")
                    continue
                if out.result is not None:
                    finished.append((flight.trial, _done(out, flight.attempt)))
                else:
                    fail(flight, out.error or "?")
            now = time.monotonic()
            for ref, flight in list(inflight.items()):
                if now - flight.started > policy.timeout_s:
                    del inflight[ref]
                    self._drop(flight.slot, replace=True)  # a hung actor cannot be trusted: kill and replace it
                    fail(flight, f"TrialTimeout: trial timed out after {policy.timeout_s:g} s")
            if queue and not inflight and not any(s.ready for s in self._slots.values()):
                starved_since = starved_since or now
                if now - starved_since > self.startup_timeout_s:
                    raise CampaignError(
                        f"no Ray worker became ready in {self.startup_timeout_s:g} s with {len(queue)} trials left "
                        f"(cluster resources {ray.cluster_resources()}; last start error: {last_start_error or '-'})"
                    )
            else:
                starved_since = None
        for trial, record in finished:
            emit(trial, record)
        if on_running:
            on_running(0)
