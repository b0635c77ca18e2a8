"""Backends that run planned trials: in this process (``serial``) or on Ray actors (``ray``).

Both share one retry policy: an attempt that raises, hangs past ``timeout_s`` or kills its worker is retried (on
another actor where there is one) up to ``retries`` times, then recorded failed with every attempt's error. Results
are handed to ``emit`` as they finish, in completion order; the driver writes them to the store.

Ray backend: with no ``address`` it starts an embedded local Ray instance (no dashboard, ``num_cpus`` = this machine's
CPUs, its temp dir from ``ray_temp_dir``); with ``address`` it joins that cluster, once something answers there
within ``connect_timeout_s``; when Ray is already initialised in this process it uses that instance and leaves it
running. ``workers`` actors (default: the cluster's CPUs) each ask for ``min(1, CPUs / workers)`` CPUs, so more
actors than cores share them — never below ``1 / MAX_ACTORS_PER_CPU`` of a CPU: a thinner pool starts capped, with
a logged note. Between dispatch rounds the backend reads the cluster's CPUs and adds actors up to ``workers``
(default: one per CPU), so nodes that join are used. Actors are spread over the nodes, and only given a trial once
they answered a readiness ping (an actor waiting for resources never burns a trial's timeout); a dead one is replaced.

Stopping (what a driver's SIGINT / SIGTERM handler relies on): ``RayBackend.close()`` kills the actors and shuts
down the local instance it started, leaving no process of its temp dir behind; safe twice and from a signal handler.
A run loop whose backend was closed under it raises ``CampaignError``. A SIGTERM handler the driver installed
survives ``ray.init`` and ``ray.shutdown``. A local instance names its driver in ``<temp_dir>/viewil-driver.json``;
the next start there, finding that driver dead (SIGKILLed), first stops every Ray process of the temp dir.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import re
import signal
import socket
import tempfile
import threading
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

__all__ = [
    "Batch",
    "RetryPolicy",
    "Backend",
    "SerialBackend",
    "RayBackend",
    "CampaignError",
    "ray_temp_dir",
    "check_ray_address",
    "stop_leftover_ray",
    "MAX_WORKERS",
    "MAX_ACTORS_PER_CPU",
]

log = logging.getLogger(__name__)

Emit = Callable[[PlannedTrial, TrialRecord], None]
OnRunning = Callable[[int], None]

#: Ray creates sockets like <temp_dir>/session_2026-01-01_00-00-00_000000_1234567/sockets/plasma_store
_RAY_SOCKET_SUFFIX = 72
_UNIX_PATH_MAX = 107
#: the most actors a RayBackend starts unless its ``max_workers`` is raised
MAX_WORKERS = 1024
#: the most actors that share one CPU (each gets at least 1 / this of a CPU); a larger pool starts capped
MAX_ACTORS_PER_CPU = 4
#: how long joining a cluster may take before the address is declared dead
CONNECT_TIMEOUT_S = 20.0
#: the file in a local instance's temp dir that names the driver owning it
OWNER_FILE = "viewil-driver.json"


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


def _split_address(address: str) -> tuple[str, int] | None:
    """("host", port) of "host:port", "ray://host:port" or "[::1]:port"; None when it has no port."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        return None
    return host.strip("[]"), int(port)


def _resolve_auto(address: str) -> str | None:
    """The host:port Ray would join for "auto" (RAY_ADDRESS, else the last ``ray start`` on this machine)."""
    if os.environ.get("RAY_ADDRESS"):
        return os.environ["RAY_ADDRESS"]
    try:
        from ray._private.services import canonicalize_bootstrap_address_or_die
    except ImportError:  # a Ray without this helper: leave "auto" to ray.init
        return None
    try:
        return str(canonicalize_bootstrap_address_or_die(address))
    except (ConnectionError, ValueError) as exc:
        raise CampaignError(f"Ray address {address!r}: {exc}") from exc


def check_ray_address(address: str, *, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Raise ``CampaignError`` naming ``address`` unless a gRPC server (Ray's GCS or client server) answers there
    within ``timeout_s``; "auto" is first resolved as Ray would. Ray itself retries an address that does not answer
    for minutes, printing warnings.
    """
    target = _resolve_auto(address) if address == "auto" else address
    if target is None:
        return
    parts = _split_address(target)
    if parts is None:
        raise CampaignError(f"Ray address {address!r}: expected 'auto', 'host:port' or 'ray://host:port'")
    host, port = parts
    shown = address if target == address else f"{address} ({target})"
    deadline = time.monotonic() + timeout_s
    why = "no answer"
    while True:  # a head that is still starting refuses connections for a moment: retry until the deadline
        left = deadline - time.monotonic()
        if left <= 0:
            raise CampaignError(
                f"the Ray cluster at {shown} does not answer ({why}) within {timeout_s:g} s: is its head running "
                "(`ray start --head`), and are the host and port right?"
            )
        try:
            with socket.create_connection((host, port), timeout=min(left, 5.0)):
                break
        except socket.gaierror as exc:
            raise CampaignError(f"Ray address {shown}: cannot resolve host {host!r} ({exc})") from exc
        except OSError as exc:
            why = exc.strerror or type(exc).__name__
            time.sleep(min(0.25, max(0.0, deadline - time.monotonic())))
    if os.environ.get("RAY_USE_TLS", "0").lower() in ("1", "true"):
        return  # a TLS cluster: the plaintext handshake below would fail; the TCP answer has to do
    try:
        import grpc
    except ImportError:
        return
    channel = grpc.insecure_channel(f"{host}:{port}")
    try:
        grpc.channel_ready_future(channel).result(timeout=max(0.1, deadline - time.monotonic()))
    except grpc.FutureTimeoutError:
        raise CampaignError(
            f"something listens at {shown} but does not speak Ray's protocol (gRPC) within {timeout_s:g} s: "
            "is that the head's GCS port (6379) or client port (ray://...:10001)?"
        ) from None
    finally:
        channel.close()


# local instances left by a killed driver ------------------------------------------------------------------------
def _start_ticks(pid: int) -> int | None:
    """A live process's start time (clock ticks since boot, field 22 of /proc/<pid>/stat); None if gone or a zombie."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return None if fields[0] in ("Z", "X") else int(fields[19])


def _readlink(path: Path) -> str:
    with contextlib.suppress(OSError):  # closed meanwhile
        return os.readlink(path)
    return ""


def _ray_processes(temp_dir: Path) -> list[int]:
    """Live Ray processes (not this one) with ``temp_dir`` on their command line or a file open under it (Linux)."""
    paths = sorted({str(temp_dir), str(temp_dir.resolve())})
    mark = re.compile("|".join(re.escape(p) + r"(?=$|[/\s'\"=,])" for p in paths))
    out = []
    for proc in Path("/proc").iterdir() if Path("/proc").is_dir() else []:
        if not proc.name.isdigit() or int(proc.name) == os.getpid() or _start_ticks(int(proc.name)) is None:
            continue
        with contextlib.suppress(OSError):  # gone, or another user's
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            if "ray" in cmd.lower() and (  # a shell tailing a log under temp_dir is left alone
                mark.search(cmd)
                or any(_readlink(fd).startswith(tuple(p + os.sep for p in paths)) for fd in (proc / "fd").iterdir())
            ):
                out.append(int(proc.name))
    return out


def _owner_alive(record: dict[str, Any]) -> bool:
    try:
        pid, host, ticks = int(record["pid"]), str(record["host"]), int(record["start_ticks"])
    except (KeyError, TypeError, ValueError):
        return False
    return host == socket.gethostname() and pid != os.getpid() and _start_ticks(pid) == ticks


def stop_leftover_ray(temp_dir: str | Path, *, wait_s: float = 10.0) -> list[int]:
    """SIGKILL the Ray processes a dead driver left running under ``temp_dir``; returns their pids.

    Raises ``CampaignError`` when the driver recorded in ``<temp_dir>/viewil-driver.json`` is alive: its Ray is in
    use and is never touched.
    """
    temp = Path(temp_dir)
    owner = temp / OWNER_FILE
    try:
        record = json.loads(owner.read_text())
    except (OSError, ValueError):
        record = {}
    if isinstance(record, dict) and _owner_alive(record):
        raise CampaignError(
            f"{temp}: its Ray instance belongs to a running driver (pid {record['pid']} on {record['host']}); "
            "wait for it to finish or stop it first"
        )
    pids = _ray_processes(temp) if temp.is_dir() else []
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signal.SIGKILL)  # a dead session's agents ignore SIGTERM
    end = time.monotonic() + wait_s
    while any(_start_ticks(pid) is not None for pid in pids) and time.monotonic() < end:
        time.sleep(0.05)
    owner.unlink(missing_ok=True)
    return pids


def _claim(temp_dir: Path) -> None:
    temp_dir.mkdir(parents=True, exist_ok=True)
    record = {"pid": os.getpid(), "host": socket.gethostname(), "start_ticks": _start_ticks(os.getpid()) or 0}
    tmp = temp_dir / f".{OWNER_FILE}.{os.getpid()}"
    tmp.write_text(json.dumps(record))
    tmp.replace(temp_dir / OWNER_FILE)


def _request_cpus(n: int) -> bool:
    """Ask the cluster's autoscaler (if any: a no-op otherwise) to make room for ``n`` CPUs; False if Ray cannot."""
    try:
        from ray.autoscaler.sdk import request_resources

        request_resources(num_cpus=n)
    except Exception:  # an older Ray, a Ray client without the autoscaler SDK: the pool still grows with the nodes
        return False
    return True


def _rearm_sigterm(handler: Any) -> None:
    """Install SIGTERM's ``handler`` again (Ray's core worker sets and resets the OS-level one behind Python)."""
    if handler not in (signal.SIG_DFL, None) and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, handler)


def _finite_positive(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"RayBackend.{name}: expected a finite number > 0, got {value!r}", key=name)
    return float(value)


def _count(name: str, value: object, *, upper: int | None = None, hint: str = "") -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"RayBackend.{name}: expected an integer, got {value!r}", key=name)
    if value < 1:
        raise ConfigError(f"RayBackend.{name}: expected >= 1, got {value}", key=name)
    if upper is not None and value > upper:
        raise ConfigError(f"RayBackend.{name}: expected <= {upper}{hint}, got {value}", key=name)
    return value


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

    workers: the most actors (default: one per cluster CPU, growing with the cluster), 1 to ``max_workers``;
    address: an existing cluster to join ("auto", "host:6379" or "ray://host:10001"), None for an embedded local
    instance; temp_dir: the local instance's temp dir (see ``ray_temp_dir``; where a killed driver's leftovers are
    found and stopped); num_cpus: CPUs the local instance may use (default: all); runtime_env: merged into the job's
    runtime env (``OMP_NUM_THREADS=1`` is always set); poll_s: how often timeouts are checked; startup_timeout_s:
    how long to wait with trials left and no actor ready before giving up; connect_timeout_s: how long ``address``
    may take to answer; grow_every_s: how often the cluster's CPUs are read to add actors for nodes that joined.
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
        connect_timeout_s: float = CONNECT_TIMEOUT_S,
        grow_every_s: float = 2.0,
        max_workers: int = MAX_WORKERS,
    ) -> None:
        self.max_workers = _count("max_workers", max_workers)
        if workers is not None:
            _count("workers", workers, upper=self.max_workers, hint=" (raise max_workers to allow more)")
        if num_cpus is not None:
            _count("num_cpus", num_cpus)
        if address is not None and (
            not isinstance(address, str) or (address != "auto" and _split_address(address) is None)
        ):
            raise ConfigError(
                f"RayBackend.address: expected 'auto', 'host:port' or 'ray://host:port', got {address!r}",
                key="address",
            )
        self.poll_s = _finite_positive("poll_s", poll_s)
        self.startup_timeout_s = _finite_positive("startup_timeout_s", startup_timeout_s)
        self.connect_timeout_s = _finite_positive("connect_timeout_s", connect_timeout_s)
        self.grow_every_s = _finite_positive("grow_every_s", grow_every_s)
        resolve(trial_fn)
        self.trial_fn = trial_fn
        self.robot_factory = robot_factory
        self._requested = workers
        self._address = address
        self._temp_dir = None if temp_dir is None else Path(temp_dir)
        self._num_cpus = num_cpus
        self._runtime_env = dict(runtime_env or {})
        self._owns_ray = False
        self._claimed: Path | None = None  # the temp dir whose owner file names this process
        self._started = False
        self._closing = False
        self._slots: dict[int, _Slot] = {}
        self._next_id = 0
        self._cpus_per_actor = 1.0
        self._n = 0
        self._actor_cls: Any = None
        self._grown_at = 0.0
        self._asked = False  # an autoscaler request is pending
        self.replaced = 0
        #: actors added because the cluster grew (nodes joined) after the pool started
        self.grown = 0
        #: what the pool's sizing did that the user should know (a capped pool); also logged
        self.notes: list[str] = []

    @property
    def workers(self) -> int:
        return self._n or (self._requested or 0)

    @property
    def address(self) -> str | None:
        return self._address

    # lifecycle ---------------------------------------------------------------------------------------------------
    def _init_ray(self) -> None:
        import ray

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
                stopped = stop_leftover_ray(self._temp_dir)  # what a SIGKILLed driver left under this run folder
                if stopped:
                    self._note(f"stopped {len(stopped)} Ray process(es) a killed driver left under {self._temp_dir}")
                _claim(self._temp_dir)
                self._claimed = self._temp_dir
                kwargs["_temp_dir"] = str(self._temp_dir)
        else:
            check_ray_address(self._address, timeout_s=self.connect_timeout_s)
            kwargs["address"] = self._address
        # ray.init replaces SIGTERM's handler with sys.exit; a handler the driver installed stays in charge
        sigterm = signal.getsignal(signal.SIGTERM)
        try:
            ray.init(**kwargs)
        except BaseException as exc:  # a start that failed or was interrupted (Ctrl-C) leaves nothing running
            with contextlib.suppress(Exception):
                ray.shutdown()
            self._release_claim()
            if not isinstance(exc, ConnectionError | RuntimeError | ValueError | TimeoutError):
                raise
            where = f"the Ray cluster at {self._address}" if self._address else "a local Ray instance"
            raise CampaignError(f"cannot start {where}: {str(exc).splitlines()[0]}") from exc
        finally:
            _rearm_sigterm(sigterm)
        self._owns_ray = True

    def _size_pool(self, cpus: float) -> None:
        """The actors' CPU share and the pool's first size, from the cluster's ``cpus``."""
        want = self._requested
        if want is None:
            self._cpus_per_actor = 1.0
            self._n = max(1, min(self.max_workers, int(cpus)))
            return
        if self._address is not None and want > cpus:
            # a joined cluster may autoscale: ask for the CPUs, start one actor per CPU present, grow as nodes join
            self._cpus_per_actor = 1.0
            self._n = max(1, min(want, int(cpus)))
            asked = self._asked = _request_cpus(want)  # persistent in the cluster until close() withdraws it
            self._note(
                f"{want} Ray workers asked for, the cluster has {cpus:g} CPUs: starting {self._n} (1 CPU each); more "
                f"start as nodes join{' (the autoscaler was asked for ' + str(want) + ' CPUs)' if asked else ''}"
            )
            return
        share = min(1.0, cpus / want) if cpus > 0 else 1.0
        # Ray resources have 1e-4 precision; round down so n actors always fit
        self._cpus_per_actor = max(1.0 / MAX_ACTORS_PER_CPU, math.floor(share * 10000) / 10000)
        self._n = max(1, min(want, self._fits(cpus)))
        if self._n < want:
            self._note(
                f"{want} Ray workers asked for, the cluster has {cpus:g} CPUs: starting {self._n} "
                f"({self._cpus_per_actor:g} CPU each, at most {MAX_ACTORS_PER_CPU} per CPU); more start as nodes join"
            )

    def _note(self, note: str) -> None:
        self.notes.append(note)
        log.warning(note)

    def _fits(self, cpus: float) -> int:
        return int(cpus / self._cpus_per_actor + 1e-6)

    def _start(self) -> None:
        if self._started:
            return
        import ray

        if not ray.is_initialized():
            self._init_ray()
        self._size_pool(float(ray.cluster_resources().get("CPU", 0.0)))
        self._started = True
        self._grown_at = time.monotonic()
        for _ in range(self._n):
            self._spawn()

    def _grow(self) -> None:
        """Add actors for CPUs that joined the cluster, up to ``workers`` (default: one per CPU)."""
        import ray

        self._grown_at = time.monotonic()
        limit = self._requested or self.max_workers
        target = min(limit, self._fits(float(ray.cluster_resources().get("CPU", 0.0))))
        while self._n < target:
            self._n += 1
            self.grown += 1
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
        with contextlib.suppress(Exception):  # already dead, or Ray shut down
            ray.kill(slot.actor, no_restart=True)
        if replace:
            self.replaced += 1
            self._spawn()

    def _release_claim(self) -> None:
        temp, self._claimed = self._claimed, None
        if temp is not None:
            stop_leftover_ray(temp)  # after ray.shutdown: agents that outlived it (none, normally)

    def close(self) -> None:
        """Kill the actors and shut down the local Ray instance this backend started (a joined cluster, or an
        instance this process had already, is left running). Safe twice and from a signal handler.
        """
        if self._closing:
            return  # re-entered (a signal arrived during close): the outer call finishes the job
        self._closing = True
        try:
            if self._started:
                self._started = False
                for slot in list(self._slots.values()):
                    self._drop(slot, replace=False)
                if self._asked:
                    self._asked = not _request_cpus(0)  # the cluster may scale down again
            if self._owns_ray:
                import ray

                self._owns_ray = False
                ray.shutdown()
                _rearm_sigterm(signal.getsignal(signal.SIGTERM))  # shutdown resets SIGTERM to the OS default
            self._release_claim()
        finally:
            self._closing = False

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
        if self._started:
            self._grow()  # a later stage: nodes may have joined since the last one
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
                    # everything left already failed here: leave it to another actor that has not tried it, ready
                    # or still starting (on a loaded machine the second may not be up yet; not past the start
                    # timeout, so an actor that never starts cannot hold the retry forever)
                    tried, now = book.tried_on[queue[0].key], time.monotonic()
                    if any(
                        s.id != slot.id and s.id not in tried and (s.ready or now - s.created < self.startup_timeout_s)
                        for s in self._slots.values()
                    ):
                        continue
                    pick = 0
                trial = queue[pick]
                del queue[pick]
                book.attempts[trial.key] += 1
                ref = slot.actor.run.remote(trial.key, trial.config.model_dump(mode="json"), trial.seed, artifacts_ref)
                slot.busy = True
                inflight[ref] = _Flight(trial, slot, book.attempts[trial.key], time.monotonic())

        def closed() -> CampaignError:
            left = len(queue) + len(inflight)
            return CampaignError(f"the Ray backend was closed with {left} trial(s) unfinished")

        while queue or inflight:
            if not self._started:  # close() ran under this loop (a signal handler, an observer)
                raise closed()
            dispatch()
            if on_running:
                on_running(len(inflight))
            for trial, record in finished:
                emit(trial, record)
            finished.clear()
            if not self._started:
                raise closed()
            pings = {s.ready_ref: s for s in self._slots.values() if s.ready_ref is not None}
            waitables = list(inflight) + list(pings)
            if not waitables:  # no actor at all (cannot happen while drops replace; kept as a guard)
                while len(self._slots) < self._n:
                    self._spawn()
                continue
            try:
                ready, _ = ray.wait(waitables, num_returns=1, timeout=self.poll_s)
            except Exception as exc:
                if not self._started:
                    raise closed() from exc
                raise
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
            if queue and now - self._grown_at >= self.grow_every_s:
                self._grow()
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
