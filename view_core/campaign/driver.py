"""The campaign driver: plan the trials, skip what the database already holds, run the rest, stream results in.

``run_campaign`` is what ``viewil campaign run`` calls. A campaign with a ``[residual]`` table runs in two stages:
the training trials, then (after fitting and saving the residual under the run folder) the evaluation trials.
Resuming is the same call on the same database: finished trials are skipped (failed ones too, unless
``retry_failed``), and a stored trial whose configuration or seed differs from the spec's is an error — results of two
different experiments are never mixed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from view_core.campaign.grid import MAIN, TRAIN, PlannedTrial, count_trials, expand, expand_training
from view_core.campaign.meta import run_metadata
from view_core.campaign.residual import fit_residual
from view_core.campaign.runner import Backend, Batch, RetryPolicy
from view_core.campaign.spec import CampaignSpec
from view_core.campaign.store import ResultStore, TrialRecord
from view_core.errors import ConfigError
from view_core.registry import Registry

__all__ = ["run_campaign", "RunSummary", "ProgressState", "default_db_path", "RichProgress", "LineProgress"]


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
    residual: dict[str, Any] | None = None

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


def _check_conflicts(store: ResultStore, campaign_id: int, trials: list[PlannedTrial], db_path: Path) -> None:
    existing = store.existing(campaign_id)
    bad = [
        (t, existing[t.key])
        for t in trials
        if t.key in existing and (existing[t.key].config_hash != t.config.digest() or existing[t.key].seed != t.seed)
    ]
    if bad:
        t, old = bad[0]
        raise ConfigError(
            f"{db_path}: holds {len(bad)} trial(s) of this campaign run with a different configuration or seed, "
            f"e.g. {t.key} (stored config {old.config_hash}, seed {old.seed}; the spec gives {t.config.digest()}, "
            f"seed {t.seed}); use another --db or restore the spec",
            source=str(db_path),
            key=t.key,
        )


def _run_stage(
    stage: str,
    trials: list[PlannedTrial],
    *,
    spec: CampaignSpec,
    store: ResultStore,
    campaign_id: int,
    run_id: int,
    backend: Backend,
    retry_failed: bool,
    observer: Observer | None,
    artifacts: dict[str, bytes] | None = None,
) -> ProgressState:
    _check_conflicts(store, campaign_id, trials, store.path)
    existing = store.existing(campaign_id)
    todo = [t for t in trials if t.key not in existing or (retry_failed and existing[t.key].status == "failed")]
    state = ProgressState(stage=stage, total=len(trials), skipped=len(trials) - len(todo))
    if observer:
        observer(state)

    def emit(trial: PlannedTrial, record: TrialRecord) -> None:
        written = store.write_trial(
            campaign_id, run_id, trial, record, label=spec.variant_label(trial.variant), replace_failed=retry_failed
        )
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
    backend.run(Batch(todo, policy, emit, on_running, artifacts))
    state.running = 0
    return state


def run_campaign(
    spec: CampaignSpec,
    *,
    backend: Backend,
    db_path: str | Path | None = None,
    retry_failed: bool = False,
    observer: Observer | None = None,
    registry: Registry | None = None,
) -> RunSummary:
    """Run (or resume) ``spec`` on ``backend`` into the database at ``db_path`` (default ``runs/<name>/results.db``).

    ``observer`` is called after every change of progress (the CLI's live bar is one); the backend is closed at the
    end. The run folder (the database's folder) also receives the residual model and the local Ray temp dir.
    """
    db = Path(db_path) if db_path is not None else default_db_path(spec)
    run_dir = db.resolve().parent
    t0 = time.perf_counter()
    registry = registry or Registry()
    summary = RunSummary(campaign=spec.name, db_path=db, backend=backend.name, workers=backend.workers, wall_s=0.0)
    with ResultStore(db) as store, backend:
        known = store.campaign(spec.name)
        if known is not None:  # refuse a changed experiment before the stored spec is touched
            plain = [t for t in expand(spec, residual_path="-") if not spec.uses_residual(t.variant)]
            _check_conflicts(store, known.id, expand_training(spec) + plain, db)
        campaign_id = store.ensure_campaign(spec, expected=count_trials(spec))
        meta = run_metadata(
            backend=backend.name,
            workers=backend.workers,
            address=backend.address,
            trial_fn=getattr(backend, "trial_fn", None),
            retry_failed=retry_failed,
        )
        run_id = store.begin_run(
            campaign_id, backend=backend.name, workers=backend.workers or None, address=backend.address, meta=meta
        )
        common: dict[str, Any] = dict(
            spec=spec,
            store=store,
            campaign_id=campaign_id,
            run_id=run_id,
            backend=backend,
            retry_failed=retry_failed,
            observer=observer,
        )
        try:
            artifacts = None
            residual_path = None
            if spec.residual is not None:
                summary.stages[TRAIN] = _run_stage(TRAIN, expand_training(spec), **common)
                path, summary.residual = fit_residual(spec, store, campaign_id, run_dir, registry)
                residual_path = str(path)
                artifacts = {residual_path: path.read_bytes()} if path.is_file() else None
            summary.stages[MAIN] = _run_stage(
                MAIN, expand(spec, residual_path=residual_path), **common, artifacts=artifacts
            )
        finally:
            summary.wall_s = time.perf_counter() - t0
            summary.workers = backend.workers
            store.end_run(
                run_id, done=summary.done, failed=summary.failed, wall_s=summary.wall_s, workers=backend.workers or None
            )
    return summary
