"""Where an arm's rollouts and failures go, per phase, from a results database (read-only).

    .venv/bin/python benchmarks/failure_modes.py runs/paper/results.db [--campaign noise] [--variant view] [--json]

Per (campaign, variant, cell): trials, successes, mean grasp / task rollouts, and each unsolved trial sorted into one
mode: ``budget in grasp`` (the grasp was never held), ``budget in task`` (held, but the task rows never all got under
the freeze threshold), ``judge disagrees`` (the explorer converged, the physical judge did not agree) or ``errored``;
with the physical judge's most common reasons, their numbers stripped ("object N cm from the goal").
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
from collections import Counter
from typing import Any

from view_core.campaign.grid import MAIN
from view_core.errors import ViewilError
from view_core.report.data import load_campaigns

_NUMBER = re.compile(r"-?\d+(\.\d+)?")


def mode(trial: Any) -> str | None:
    """The failure mode of an unsolved trial, None for a solved one."""
    if trial.status != "done":
        return "errored"
    if trial.success:
        return None
    if trial.explorer_done:
        return "judge disagrees"
    return "budget in task" if (trial.task_rollouts or 0) > 0 else "budget in grasp"


def summarise(db: str, campaign: str | None, variant: str | None) -> list[dict[str, Any]]:
    rows = []
    for data in load_campaigns(db, campaign=campaign, rollouts=False):
        groups: dict[tuple[str, str], list[Any]] = {}
        for t in data.trials:
            if t.stage == MAIN and (variant is None or t.variant == variant):
                groups.setdefault((t.variant, t.cell_json), []).append(t)
        for (var, cell), ts in groups.items():
            done = [t for t in ts if t.status == "done"]
            modes = Counter(m for t in ts if (m := mode(t)) is not None)
            reasons = Counter(_NUMBER.sub("N", t.physics_reason or "") for t in done if not t.success)
            rows.append(
                {
                    "campaign": data.name,
                    "variant": var,
                    "cell": json.loads(cell),
                    "trials": len(ts),
                    "successes": sum(1 for t in ts if t.success),
                    "grasp_rollouts": statistics.mean(t.grasp_rollouts for t in done) if done else None,
                    "task_rollouts": statistics.mean(t.task_rollouts for t in done) if done else None,
                    "modes": dict(modes),
                    "reasons": dict(reasons.most_common(3)),
                }
            )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("db")
    ap.add_argument("--campaign")
    ap.add_argument("--variant")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    try:
        rows = summarise(a.db, a.campaign, a.variant)
    except ViewilError as exc:  # a missing or unreadable database, an unknown campaign: one line naming it
        raise SystemExit(f"error: {exc}") from None
    if a.json:
        print(json.dumps(rows))
        return
    for r in rows:
        cell = " ".join(f"{k}={v}" for k, v in sorted(r["cell"].items()))
        g, t = r["grasp_rollouts"], r["task_rollouts"]
        print(
            f"{r['campaign']:12s} {r['variant']:24s} {cell:34s} {r['successes']:3d}/{r['trials']:<3d}"
            f" grasp {g if g is None else round(g, 1)!s:>5s} task {t if t is None else round(t, 1)!s:>5s}"
            f"  {r['modes']}  {r['reasons']}"
        )


if __name__ == "__main__":
    main()
