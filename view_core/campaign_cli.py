"""``viewil campaign run | status | export`` and ``viewil report``, added to the main parser by ``add_parsers``."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

from view_core.errors import ConfigError

__all__ = ["add_parsers"]


#: the most Ray actors / local CPUs a run may ask for (a cluster larger than this is a deliberate edit away)
MAX_WORKERS = 4096


def _positive(text: str, high: int | None = None) -> int:
    """A plain positive integer ("5", not "5.0", "1e3" or "true"), at most ``high``."""
    try:
        value = int(text, 10)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from exc
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    if high is not None and value > high:
        raise argparse.ArgumentTypeError(f"expected at most {high}, got {value}")
    return value


def _workers(text: str) -> int:
    return _positive(text, MAX_WORKERS)


_workers.__name__ = "integer"


def _cmd_run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from view_core.campaign import RayBackend, RichProgress, SerialBackend, default_db_path, load_spec, run_campaign
    from view_core.campaign.driver import LineProgress, RunInterrupted
    from view_core.campaign.runner import ray_temp_dir
    from view_core.campaign.spec import check_plugins
    from view_core.registry import Registry

    registry = Registry()
    spec = load_spec(args.spec)
    # every plugin the trials create: loaded and its parameter values validated before anything runs
    check_plugins(spec, registry)
    if args.trials is not None:
        spec = spec.with_trials(args.trials)
    db = Path(args.db) if args.db else default_db_path(spec)
    robot_factory = None if args.robot_factory == "none" else args.robot_factory
    if args.backend == "serial":
        if args.address:
            raise ConfigError("--address needs --backend ray", key="address")
        backend: Any = SerialBackend(trial_fn=args.trial_fn, robot_factory=robot_factory)
    else:
        backend = RayBackend(
            workers=args.workers,
            address=args.address,
            num_cpus=args.num_cpus,
            temp_dir=None if args.address else ray_temp_dir(db.resolve().parent),
            trial_fn=args.trial_fn,
            robot_factory=robot_factory,
        )
    console = Console(stderr=True)
    console.print(f"campaign [bold]{spec.name}[/bold] from {args.spec} -> {db} ({args.backend})", highlight=False)

    def notify(text: str) -> None:
        console.print(f"note: {text}", highlight=False, markup=False)

    common: dict[str, Any] = dict(
        backend=backend,
        db_path=db,
        retry_failed=args.retry_failed,
        extend=args.extend,
        registry=registry,
        notify=notify,
    )
    try:
        if args.no_progress:
            summary = run_campaign(spec, **common)
        else:
            with RichProgress() if console.is_terminal else LineProgress() as bar:
                summary = run_campaign(spec, observer=bar, **common)
    except RunInterrupted as exc:
        console.print(
            f"stopped by {exc.signame}: the run is recorded as interrupted; what finished is stored, and the same "
            "command resumes it",
            highlight=False,
        )
        return 143 if exc.signame == "SIGTERM" else 130
    console.print(
        f"{summary.done} done, {summary.failed} failed, {summary.skipped} already in the database; "
        f"{summary.wall_s:.1f} s on {summary.workers} worker(s)",
        highlight=False,
    )
    _print_status(db, campaign=spec.name, console=console)
    return 0


def _status_data(db: Path, campaign: str | None = None) -> list[dict[str, Any]]:
    from view_core.report.data import load_campaigns

    out = []
    for data in load_campaigns(db, campaign=campaign, rollouts=False):
        counts = {"done": 0, "failed": 0}
        per_stage: dict[str, dict[str, int]] = {}
        for t in data.trials:
            counts[t.status] += 1
            st = per_stage.setdefault(t.stage, {"done": 0, "failed": 0})
            st[t.status] += 1
        expected = data.expected
        stages = {
            stage: {
                **per_stage.get(stage, {"done": 0, "failed": 0}),
                "planned": n,
                "remaining": max(0, n - sum(per_stage.get(stage, {}).values())),
            }
            for stage, n in expected.items()
            if n
        }
        out.append(
            {
                "campaign": data.name,
                "axes": list(data.spec.axes),
                "planned": sum(expected.values()),
                **counts,
                "remaining": sum(s["remaining"] for s in stages.values()),
                "stages": stages,
                "running": any(r.status == "running" for r in data.runs[-1:]),
                "last_run": None if not data.runs else data.runs[-1].status,
                "cells": [s.to_dict() for s in data.summaries],
            }
        )
    return out


def _fmt(x: float | None, spec: str = ".1f") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def _print_status(db: Path, *, campaign: str | None = None, console: Any = None) -> None:
    from rich.console import Console
    from rich.table import Table

    console = console or Console()
    if not console.is_terminal:
        console.width = max(console.width, 160)  # a pipe or a log file: do not squeeze the table into 80 columns
    for c in _status_data(db, campaign):
        state = {
            None: "never run",
            "running": "a run is in progress (or was killed)",
            "finished": "the last run finished",
            "interrupted": "the last run was interrupted",
            "failed": "the last run failed",
        }.get(c["last_run"], str(c["last_run"]))
        console.print(
            f"[bold]{c['campaign']}[/bold]: {c['done']} done, {c['failed']} failed, {c['remaining']} remaining "
            f"of {c['planned']} ({state})",
            highlight=False,
        )
        cells = c["cells"]
        axes = c["axes"]
        stages = {s["stage"] for s in cells}
        table = Table(show_edge=False)
        columns = (["stage"] if len(stages) > 1 else []) + ["variant", *axes]
        for col in (*columns, "trials", "success", "95% CI", "rollouts", "± SEM", "errors"):
            table.add_column(col, no_wrap=True)
        for s in cells:
            table.add_row(
                *([s["stage"]] if len(stages) > 1 else []),
                s["label"],
                *[str(s["cell"].get(a, "-")) for a in axes],
                str(s["trials"]),
                f"{100 * s['rate']:.0f}%",
                f"{100 * s['rate_lo']:.0f}-{100 * s['rate_hi']:.0f}%",
                _fmt(s["rollouts_mean"]),
                _fmt(s["rollouts_sem"]),
                str(s["errors"]),
            )
        console.print(table)


def _cmd_status(args: argparse.Namespace) -> int:
    db = Path(args.db)
    if args.json:
        sys.stdout.write(json.dumps(_status_data(db, args.campaign), sort_keys=True) + "\n")
    else:
        _print_status(db, campaign=args.campaign)
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from view_core.campaign.export import export

    n = export(args.db, args.out, table=args.table, campaign=args.campaign)
    sys.stderr.write(f"wrote {n} {args.table} rows to {args.out}\n")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from view_core.report import write_report

    files = write_report(args.db, args.out, campaign=args.campaign)
    sys.stderr.write(f"wrote {files.markdown}, {files.html} and {len(files.all()) - 2} figure files\n")
    return 0


def add_parsers(sub: Any) -> None:
    """Add ``campaign`` (run, status, export) and ``report`` to the main parser's subcommands."""
    from view_core.campaign.worker import DEFAULT_ROBOT_FACTORY, DEFAULT_TRIAL_FN

    campaign = sub.add_parser("campaign", help="run, inspect and export ablation campaigns")
    csub = campaign.add_subparsers(dest="campaign_command", required=True)

    run = csub.add_parser("run", help="run (or resume) a campaign spec into a results database")
    run.add_argument("spec", help="campaign TOML file (see campaigns/)")
    run.add_argument("--db", help="results database (default runs/<campaign>/results.db)")
    run.add_argument("--backend", choices=["ray", "serial"], default="ray")
    run.add_argument(
        "--workers", type=_workers, help=f"Ray actors, at most {MAX_WORKERS} (default: the cluster's CPUs)"
    )
    run.add_argument("--address", help="join this Ray cluster ('auto', 'ray://host:10001') instead of starting one")
    run.add_argument("--num-cpus", type=_workers, help="CPUs a local Ray instance may use (default: all)")
    run.add_argument("--trials", type=_positive, help="override trials per cell (quick checks)")
    run.add_argument("--retry-failed", action="store_true", help="run trials recorded as failed again")
    run.add_argument(
        "--extend",
        action="store_true",
        help="grow the stored campaign (more trials per cell, new axis values or variants); recorded as an extension",
    )
    run.add_argument("--no-progress", action="store_true", help="no live progress bar")
    run.add_argument("--trial-fn", default=DEFAULT_TRIAL_FN, help=argparse.SUPPRESS)
    run.add_argument("--robot-factory", default=DEFAULT_ROBOT_FACTORY, help=argparse.SUPPRESS)
    run.set_defaults(func=_cmd_run)

    status = csub.add_parser("status", help="progress and per-cell summaries of a results database")
    status.add_argument("--db", required=True)
    status.add_argument("--campaign", help="only this campaign")
    status.add_argument("--json", action="store_true")
    status.set_defaults(func=_cmd_status)

    exp = csub.add_parser("export", help="write trials (or rollouts) to CSV or Parquet")
    exp.add_argument("--db", required=True)
    exp.add_argument("--out", required=True, help="FILE.csv or FILE.parquet")
    exp.add_argument("--table", choices=["trials", "rollouts"], default="trials")
    exp.add_argument("--campaign", help="only this campaign")
    exp.set_defaults(func=_cmd_export)

    report = sub.add_parser("report", help="paper-style figures and report.md / report.html from a results database")
    report.add_argument("--db", required=True)
    report.add_argument("--out", required=True, help="output folder")
    report.add_argument("--campaign", help="only this campaign")
    report.set_defaults(func=_cmd_report)
    os.environ.setdefault("MPLBACKEND", "Agg")
