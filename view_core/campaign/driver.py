"""The campaign driver: plan the trials, skip what the database already holds, run the rest, stream results in.

``run_campaign`` is what ``viewil campaign run`` calls. A campaign with a ``[residual]`` table runs in two stages:
the training trials, then (after fitting and saving the residual under the run folder) the evaluation trials.

One experiment per campaign name: the driver takes the database's run lease (a second driver is refused, naming the
holder), then compares the spec with the stored one (``compare_specs``). The same experiment resumes: finished trials
are skipped (failed ones too, unless ``retry_failed``); fewer trials per cell (``--trials``) run a subset and leave the
stored spec as it is; growing it (more trials per cell, a new axis value or variant) needs ``extend=True`` and is
recorded on the run row; any other change is refused with a message saying how to start a new campaign or database.
Every trial write checks the stored spec digest in its transaction, and a result that cannot be stored (a NaN score,
an oversize value) is recorded as a failed trial with that error. SIGINT and SIGTERM stop the run: the backend is
closed and the run row marked interrupted.

The trained residual is an artifact named by its sha256 under the run folder (``view_core.campaign.residual``); trial
configs refer to it by that relative name, so a run folder can be moved or copied and resumed. The backend is handed
configs whose ``residual_path`` is the file's absolute path on this machine (the Ray backend ships its bytes).
"""

from __future__ import annotations

import itertools
import json
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any, Literal

from view_core.campaign.grid import MAIN, TRAIN, PlannedTrial, count_trials, format_value, iter_training, iter_trials
from view_core.campaign.meta import run_metadata
from view_core.campaign.residual import ResidualModel, check_model_loads, fit_residuals
from view_core.campaign.rows import CampaignRow, RunStatus
from view_core.campaign.runner import Backend, Batch, RetryPolicy
from view_core.campaign.spec import CampaignSpec
from view_core.campaign.store import LEASE_TIMEOUT_S, ResultStore, TrialRecord
from view_core.errors import ConfigError, ShapeError
from view_core.registry import Registry

__all__ = [
    "run_campaign",
    "compare_specs",
    "SpecComparison",
    "RunInterrupted",
    "RunSummary",
    "ProgressState",
    "default_db_path",
    "RichProgress",
    "LineProgress",
]


#: trials handed to the backend per ``Backend.run``: the driver streams the grid in batches of this size
BATCH_TRIALS = 10_000


class RunInterrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM stopped the run (a KeyboardInterrupt, so no ``except Exception`` in a trial swallows it)."""

    def __init__(self, signame: str) -> None:
        super().__init__(signame)
        self.signame = signame


def default_db_path(spec: CampaignSpec) -> Path:
    """runs/<campaign name>/results.db, relative to the working directory."""
    return Path("runs") / spec.name / "results.db"


@dataclass
class ProgressState:
    """What the progress display shows; handed to observers after every change."""

    stage: str
    total: int
    skipped: int = 0
    done: int = 0
    failed: int = 0
    running: int = 0
    last: PlannedTrial | None = None
    last_record: TrialRecord | None = None

    @property
    def finished(self) -> int:
        return self.done + self.failed


Observer = Callable[[ProgressState], None]


@dataclass
class RunSummary:
    campaign: str
    db_path: Path
    backend: str
    workers: int
    wall_s: float
    stages: dict[str, ProgressState] = field(default_factory=dict)
    residuals: list[dict[str, Any]] = field(default_factory=list)  # each residual fit's training metadata
    notes: list[str] = field(default_factory=list)

    @property
    def done(self) -> int:
        return sum(s.done for s in self.stages.values())

    @property
    def failed(self) -> int:
        return sum(s.failed for s in self.stages.values())

    @property
    def skipped(self) -> int:
        return sum(s.skipped for s in self.stages.values())


class RichProgress:
    """A live bar on stderr: done / failed / running / ETA, one task per stage."""

    def __init__(self) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn(
                "[green]{task.fields[done]} done[/] [red]{task.fields[failed]} failed[/]"
                " [cyan]{task.fields[running]} running[/]"
            ),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=False,
        )
        self._tasks: dict[str, Any] = {}

    def __enter__(self) -> RichProgress:
        self._progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._progress.stop()

    def __call__(self, state: ProgressState) -> None:
        task = self._tasks.get(state.stage)
        todo = state.total - state.skipped
        if task is None:
            task = self._progress.add_task(state.stage, total=todo, done=0, failed=0, running=0)
            self._tasks[state.stage] = task
        self._progress.update(
            task, completed=state.finished, done=state.done, failed=state.failed, running=state.running
        )


class LineProgress:
    """Progress for logs (stderr not a terminal): one line per stage start and then at most every ``every_s``."""

    def __init__(self, every_s: float = 15.0, stream: Any = None) -> None:
        import sys

        self.every_s = every_s
        self._stream = stream or sys.stderr
        self._last: dict[str, float] = {}
        self._t0 = time.monotonic()

    def __enter__(self) -> LineProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def __call__(self, state: ProgressState) -> None:
        now = time.monotonic()
        todo = state.total - state.skipped
        first = state.stage not in self._last
        final = state.finished >= todo and state.running == 0
        if not (first or final or now - self._last[state.stage] >= self.every_s):
            return
        self._last[state.stage] = now
        self._stream.write(
            f"[{now - self._t0:7.1f} s] {state.stage}: {state.finished}/{todo} ({state.done} done, "
            f"{state.failed} failed, {state.running} running; {state.skipped} already stored)\n"
        )
        self._stream.flush()


SpecRelation = Literal["same", "subset", "extension", "change"]


@dataclass(frozen=True)
class SpecComparison:
    """How a spec relates to the stored one: the same experiment, a subset of it (fewer trials per cell), an
    extension (more trials per cell, new axis values or variants; ``added`` says what) or a change (``changes``).
    """

    relation: SpecRelation
    added: dict[str, Any] = field(default_factory=dict)
    changes: list[str] = field(default_factory=list)


def _identity(data: dict[str, Any]) -> dict[str, Any]:
    """The spec's JSON without what may grow (trials per cell, training trials, axis values, variants) and the
    raisable ``[limits]``, which bound a spec but do not change its trials.
    """
    out = {k: v for k, v in data.items() if k not in ("axes", "variants", "limits")}  # limits: not the experiment
    out["campaign"] = {k: v for k, v in data["campaign"].items() if k != "trials"}
    if data.get("residual") is not None:
        out["residual"] = {k: v for k, v in data["residual"].items() if k != "train_trials"}
    out["axis_names"] = sorted(data.get("axes", {}))
    return out


def _diff(old: Any, new: Any, where: str) -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new), key=str):
            out += _diff(old.get(key), new.get(key), f"{where}.{key}" if where else str(key))
        return out
    return [] if old == new else [f"{where}: {old!r} -> {new!r}"]


def compare_specs(stored: dict[str, Any], spec: CampaignSpec) -> SpecComparison:
    """``spec`` against the stored spec's JSON (``campaigns.spec_json``)."""
    new = spec.to_json()
    changes = _diff(_identity(stored), _identity(new), "")
    added: dict[str, Any] = {}
    removed: list[str] = []
    for axis, values in stored.get("axes", {}).items():
        if axis not in new.get("axes", {}):
            continue  # reported by the identity (axis_names)
        old_v = {format_value(v) for v in values}
        new_v = {format_value(v) for v in new["axes"][axis]}
        removed += [f"axes.{axis}: value {v} removed" for v in sorted(old_v - new_v)]
        if new_v - old_v:
            added.setdefault("axes", {})[axis] = sorted(new_v - old_v)
    for name, variant in stored["variants"].items():
        if name not in new["variants"]:
            removed.append(f"variants.{name}: removed")
        elif new["variants"][name] != variant:
            changes += _diff(variant, new["variants"][name], f"variants.{name}")
    grown = [v for v in new["variants"] if v not in stored["variants"]]
    if grown:
        added["variants"] = grown
    fewer = []
    for table, key in (("campaign", "trials"), ("residual", "train_trials")):
        old_n = (stored.get(table) or {}).get(key)
        new_n = (new.get(table) or {}).get(key)
        if old_n is None or new_n is None or old_n == new_n:
            continue
        if new_n > old_n:
            added[f"{table}.{key}"] = [old_n, new_n]
        else:
            fewer.append(f"{table}.{key}: {old_n} -> {new_n}")
    if changes or removed:
        return SpecComparison("change", added, changes + removed)
    if added and fewer:
        return SpecComparison("change", added, [f"{f} (fewer, while the spec also grows)" for f in fewer])
    if added:
        return SpecComparison("extension", added)
    return SpecComparison("subset" if fewer else "same")


def describe_extension(added: dict[str, Any]) -> str:
    """What an extension added, in one line ("axes.task + move; campaign.trials 3 -> 5")."""
    parts = []
    for key, value in added.items():
        if key in ("from", "to"):
            continue
        if key == "axes":
            parts += [f"axes.{a} + {', '.join(v)}" for a, v in value.items()]
        elif key == "variants":
            parts.append(f"variants + {', '.join(value)}")
        else:
            parts.append(f"{key} {value[0]} -> {value[1]}")
    return "; ".join(parts)


def _plan_campaign(
    store: ResultStore, spec: CampaignSpec, *, extend: bool, db: Path
) -> tuple[int, str, dict[str, Any] | None]:
    """The campaign's id, the stored spec digest the trials are checked against, and the extension made (if any)."""
    known = store.campaign(spec.name)
    if known is None:
        return store.ensure_campaign(spec, expected=count_trials(spec)), spec.digest(), None
    cmp = compare_specs(json.loads(known.spec_json), spec)
    fresh = "give [campaign] a new name, or use another --db"
    if cmp.relation == "change":
        shown = "; ".join(cmp.changes[:3]) + (f" (and {len(cmp.changes) - 3} more)" if len(cmp.changes) > 3 else "")
        raise ConfigError(
            f"{db}: campaign {spec.name!r} holds results of another spec ({shown}); an experiment's spec cannot "
            f"change: to run this one, {fresh}",
            source=str(db),
            key="campaign.name",
        )
    if cmp.relation == "extension":
        if not extend:
            raise ConfigError(
                f"{db}: this spec grows campaign {spec.name!r} ({describe_extension(cmp.added)}); pass --extend to "
                f"add it to the stored experiment (recorded as an extension), or {fresh}",
                source=str(db),
                key="campaign.name",
            )
        _refuse_conflicts(store, known, spec, db)
        campaign_id = store.ensure_campaign(spec, expected=count_trials(spec), replace=True)
        return campaign_id, spec.digest(), {"from": known.spec_digest, "to": spec.digest(), **cmp.added}
    _refuse_conflicts(store, known, spec, db)
    return known.id, known.spec_digest, None


def _refuse_conflicts(store: ResultStore, known: CampaignRow, spec: CampaignSpec, db: Path) -> None:
    """A stored trial whose config or seed differs from this spec's (e.g. a LearnConfig default that changed)."""
    plain = (t for t in iter_trials(spec, residual_path="-") if not spec.uses_residual(t.variant))
    _check_conflicts(store, known.id, itertools.chain(iter_training(spec), plain), db)


def _check_conflicts(store: ResultStore, campaign_id: int, trials: Iterable[PlannedTrial], db_path: Path) -> None:
    existing = store.existing(campaign_id)
    first: tuple[PlannedTrial, Any] | None = None
    n_bad = 0
    for t in trials:  # streamed: the grid is never held whole
        old = existing.get(t.key)
        if old is not None and (old.config_hash != t.config.digest() or old.seed != t.seed):
            n_bad += 1
            first = first or (t, old)
    if first is not None:
        t, old = first
        raise ConfigError(
            f"{db_path}: holds {n_bad} trial(s) of this campaign run with a different configuration or seed, "
            f"e.g. {t.key} (stored config {old.config_hash}, seed {old.seed}; the spec gives {t.config.digest()}, "
            f"seed {t.seed}); use another --db or restore the spec",
            source=str(db_path),
            key=t.key,
        )


def _run_stage(
    stage: str,
    trials: Callable[[], Iterable[PlannedTrial]],
    *,
    spec: CampaignSpec,
    store: ResultStore,
    campaign_id: int,
    run_id: int,
    spec_digest: str,
    backend: Backend,
    retry_failed: bool,
    observer: Observer | None,
    run_as: dict[str, PlannedTrial] | None = None,
    artifacts: dict[str, bytes] | None = None,
) -> ProgressState:
    """Run what of the stage's trials is not stored, streamed from ``trials()`` (called once to check and count, once
    to run) to the backend in batches of ``BATCH_TRIALS``, so memory does not grow with the grid. ``run_as``: by key,
    the trial the backend runs in a stored trial's place (the same trial with a machine-local residual path).
    """
    _check_conflicts(store, campaign_id, trials(), store.path)
    existing = store.existing(campaign_id)

    def needed(t: PlannedTrial) -> bool:
        return t.key not in existing or (retry_failed and existing[t.key].status == "failed")

    total = n_todo = 0
    for t in trials():
        total += 1
        n_todo += needed(t)
    state = ProgressState(stage=stage, total=total, skipped=total - n_todo)
    stored_as = {t.key: t for t in trials() if t.key in run_as} if run_as else {}
    if observer:
        observer(state)

    def write(trial: PlannedTrial, record: TrialRecord) -> bool:
        return store.write_trial(
            campaign_id,
            run_id,
            trial,
            record,
            label=spec.variant_label(trial.variant),
            replace_failed=retry_failed,
            spec_digest=spec_digest,
        )

    def emit(ran: PlannedTrial, record: TrialRecord) -> None:
        trial = stored_as.get(ran.key, ran)
        try:
            written = write(trial, record)
        except ShapeError as exc:  # the result cannot be stored: a failed trial with that error, and go on
            record = TrialRecord(
                status="failed",
                result=None,
                error=str(exc),
                attempts=record.attempts,
                node=record.node,
                worker_pid=record.worker_pid,
                wall_s=record.wall_s,
            )
            written = write(trial, record)
        if written:
            if record.status == "done":
                state.done += 1
            else:
                state.failed += 1
        state.last, state.last_record = trial, record
        if observer:
            observer(state)

    def on_running(n: int) -> None:
        if n != state.running:
            state.running = n
            if observer:
                observer(state)

    policy = RetryPolicy(timeout_s=spec.campaign.timeout_s, retries=spec.campaign.retries)
    runnable = ((run_as or {}).get(t.key, t) for t in trials() if needed(t))
    while batch := list(itertools.islice(runnable, BATCH_TRIALS)):
        backend.run(Batch(batch, policy, emit, on_running, artifacts))
    state.running = 0
    return state


@contextmanager
def _signals_stop_the_run() -> Iterator[None]:
    """SIGINT and SIGTERM raise RunInterrupted in the main thread while the run lasts (elsewhere: unchanged)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum: int, frame: FrameType | None) -> None:
        raise RunInterrupted(signal.Signals(signum).name)

    old = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _residual_trials(
    spec: CampaignSpec, models: Sequence[ResidualModel]
) -> tuple[Callable[[], Iterator[PlannedTrial]], dict[str, PlannedTrial], dict[str, bytes]]:
    """The evaluation trials as stored (each model by its run-folder name, streamed), as run where a model is used
    (its path here, by key), and the models' bytes.
    """
    names = [m.name for m in models]
    local = {m.name: str(m.path) for m in models}
    run_as = {
        t.key: PlannedTrial(
            key=t.key,
            stage=t.stage,
            variant=t.variant,
            cell=t.cell,
            index=t.index,
            seed=t.seed,
            config=t.config.model_copy(update={"residual_path": local[t.config.residual_path]}),
        )
        for t in iter_trials(spec, residual_path=names)
        if t.config.residual_path is not None
    }
    files = {str(m.path): m.path.read_bytes() for m in models}
    return (lambda: iter_trials(spec, residual_path=names)), run_as, files


def run_campaign(
    spec: CampaignSpec,
    *,
    backend: Backend,
    db_path: str | Path | None = None,
    retry_failed: bool = False,
    extend: bool = False,
    observer: Observer | None = None,
    registry: Registry | None = None,
    notify: Callable[[str], None] | None = None,
    lease_timeout_s: float = LEASE_TIMEOUT_S,
) -> RunSummary:
    """Run (or resume, or with ``extend`` grow) ``spec`` on ``backend`` into the database at ``db_path`` (default
    ``runs/<name>/results.db``).

    ``observer`` is called after every change of progress (the CLI's live bar is one); ``notify`` with notes worth a
    line (a stale lease taken over, an extension, a residual model reused); the backend is closed at the end. The
    run folder (the database's folder) also receives the residual model and the local Ray temp dir. ConfigError
    (LeaseHeld among them) before anything runs: another driver holds the database, or the spec is not the stored
    experiment's. RunInterrupted (a KeyboardInterrupt) after SIGINT or SIGTERM, the run marked interrupted.
    """
    db = Path(db_path) if db_path is not None else default_db_path(spec)
    run_dir = db.resolve().parent
    t0 = time.perf_counter()
    registry = registry or Registry()
    summary = RunSummary(campaign=spec.name, db_path=db, backend=backend.name, workers=backend.workers, wall_s=0.0)

    def note(text: str) -> None:
        summary.notes.append(text)
        if notify:
            notify(text)

    with _signals_stop_the_run(), ResultStore(db, lease_timeout_s=lease_timeout_s) as store:
        run_id: int | None = None
        status: RunStatus = "failed"
        reason: str | None = None
        try:
            with backend:
                taken = store.acquire_lease(spec.name)
                if taken:
                    note(taken)
                if store.upgraded_from is not None:
                    note(
                        f"{db}: results database upgraded from schema {store.upgraded_from} to 3 (rollouts gained "
                        "holding_physics and occluded_rows; stored results and hashes unchanged)"
                    )
                campaign_id, digest, extension = _plan_campaign(store, spec, extend=extend, db=db)
                if extension is not None:
                    note(f"campaign {spec.name!r} extended: {describe_extension(extension)}")
                meta = run_metadata(
                    backend=backend.name,
                    workers=backend.workers,
                    address=backend.address,
                    trial_fn=getattr(backend, "trial_fn", None),
                    retry_failed=retry_failed,
                    extend=extend,
                )
                run_id = store.begin_run(
                    campaign_id,
                    backend=backend.name,
                    workers=backend.workers or None,
                    address=backend.address,
                    meta=meta,
                    spec_digest=digest,
                    extension=extension,
                )
                common: dict[str, Any] = dict(
                    spec=spec,
                    store=store,
                    campaign_id=campaign_id,
                    run_id=run_id,
                    spec_digest=digest,
                    backend=backend,
                    retry_failed=retry_failed,
                    observer=observer,
                )
                if spec.residual is None:
                    summary.stages[MAIN] = _run_stage(MAIN, lambda: iter_trials(spec), **common)
                else:
                    summary.stages[TRAIN] = _run_stage(TRAIN, lambda: iter_training(spec), **common)
                    models = fit_residuals(spec, store, campaign_id, run_dir, registry)
                    for model in models:
                        if model.note:
                            note(model.note)
                        check_model_loads(model, spec.residual.plugin, registry)
                    summary.residuals = [m.meta for m in models]
                    trials, run_as, artifacts = _residual_trials(spec, models)
                    summary.stages[MAIN] = _run_stage(MAIN, trials, **common, run_as=run_as, artifacts=artifacts)
            status = "finished"
        except RunInterrupted as exc:
            status, reason = "interrupted", f"stopped by {exc.signame}"
            raise
        except KeyboardInterrupt:
            status, reason = "interrupted", "stopped by SIGINT"
            raise
        except BaseException as exc:
            reason = f"{type(exc).__name__}: {(str(exc).splitlines() or [''])[0]}"
            raise
        finally:
            summary.wall_s = time.perf_counter() - t0
            summary.workers = backend.workers
            if run_id is not None:
                store.end_run(
                    run_id, status=status, reason=reason, wall_s=summary.wall_s, workers=backend.workers or None
                )
    return summary
