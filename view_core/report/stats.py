"""Per-cell statistics of a campaign: success rate with its Wilson interval, rollouts mean +- SEM, wall time.

Conventions (stated in every report): a trial that errored out (crashed or timed out after its retries) counts as a
trial that did not succeed; rollout counts average over the trials that ran (an errored trial has none). The SEM is
the sample standard deviation (ddof=1) over sqrt(n); undefined (NaN) below two trials.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from view_core.campaign.rows import TrialRow

__all__ = ["wilson", "mean_sem", "CellSummary", "summarize", "percent_change", "learning_curve"]

Z95 = 1.959963984540054


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95% by default); (0, 1) when n = 0."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_sem(values: Sequence[float]) -> tuple[float, float]:
    """(mean, standard error of the mean); NaN for what is undefined."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return math.nan, math.nan
    if x.size == 1:
        return float(x[0]), math.nan
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size))


@dataclass(frozen=True, kw_only=True)
class CellSummary:
    """One (stage, variant, grid cell) of a campaign."""

    stage: str
    variant: str
    label: str
    cell: dict[str, Any]
    trials: int
    errors: int
    successes: int
    rate: float
    rate_lo: float
    rate_hi: float
    rollouts_mean: float
    rollouts_sem: float
    solved_rollouts_mean: float
    solved_rollouts_sem: float
    grasp_rollouts_mean: float
    task_rollouts_mean: float
    wall_mean_s: float
    wall_total_s: float
    keys: list[str] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "keys"}
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in out.items()}


def summarize(
    rows: Sequence[TrialRow],
    *,
    variant_order: Sequence[str] = (),
    cell_order: Sequence[dict[str, Any]] = (),
    labels: dict[str, str] | None = None,
) -> list[CellSummary]:
    """Trial rows (``ResultStore.trials``) -> one summary per (stage, variant, cell), in the spec's order."""
    groups: dict[tuple[str, str, str], list[TrialRow]] = {}
    for row in rows:
        groups.setdefault((row.stage, row.variant, row.cell_json), []).append(row)
    vrank = {v: i for i, v in enumerate(variant_order)}
    crank = {json.dumps(c, sort_keys=True): i for i, c in enumerate(cell_order)}
    srank = {"train": 0, "main": 1}

    def order(k: tuple[str, str, str]) -> tuple[int, int, int, str, str]:
        stage, variant, cell = k
        return srank.get(stage, 2), crank.get(cell, len(crank)), vrank.get(variant, len(vrank)), cell, variant

    out = []
    for stage, variant, cell in sorted(groups, key=order):
        group = groups[(stage, variant, cell)]
        ran = [r for r in group if r.status == "done"]
        solved = [r for r in ran if r.success]
        k, n = len(solved), len(group)
        lo, hi = wilson(k, n)
        rm, rs = mean_sem(_values(r.rollouts for r in ran))
        sm, ss = mean_sem(_values(r.rollouts for r in solved))
        walls = [r.wall_s for r in ran if r.wall_s is not None]
        out.append(
            CellSummary(
                stage=stage,
                variant=variant,
                label=(labels or {}).get(variant, variant),
                cell=json.loads(cell),
                trials=n,
                errors=n - len(ran),
                successes=k,
                rate=k / n if n else math.nan,
                rate_lo=lo,
                rate_hi=hi,
                rollouts_mean=rm,
                rollouts_sem=rs,
                solved_rollouts_mean=sm,
                solved_rollouts_sem=ss,
                grasp_rollouts_mean=mean_sem(_values(r.grasp_rollouts for r in ran))[0],
                task_rollouts_mean=mean_sem(_values(r.task_rollouts for r in ran))[0],
                wall_mean_s=mean_sem(walls)[0],
                wall_total_s=float(sum(walls)),
                keys=sorted(r.key for r in group),
            )
        )
    return out


def _values(column: Iterable[float | None]) -> list[float]:
    """A result column of trials that ran, as floats (a missing value, which a done trial never has, is NaN)."""
    return [math.nan if v is None else float(v) for v in column]


def percent_change(baseline: float, treatment: float) -> float:
    """100 * (treatment - baseline) / baseline: negative is a decrease."""
    if not baseline or math.isnan(baseline) or math.isnan(treatment):
        return math.nan
    return 100.0 * (treatment - baseline) / baseline


def learning_curve(trial_rewards: Sequence[Sequence[float]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Best reward so far vs rollout, over trials.

    trial_rewards: per trial, the best reward of each of its rollouts in order. A trial that stopped (converged or
    ran out of budget) keeps its final best value for the later rollouts, so every rollout index averages over all
    trials. Returns (rollout numbers (R,) from 1, mean (R,), SEM (R,)).
    """
    runs = [np.maximum.accumulate(np.asarray(r, dtype=np.float64)) for r in trial_rewards if len(r)]
    if not runs:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    length = max(len(r) for r in runs)
    grid = np.stack([np.concatenate([r, np.full(length - len(r), r[-1])]) for r in runs])
    mean = grid.mean(axis=0)
    sem = grid.std(axis=0, ddof=1) / math.sqrt(len(runs)) if len(runs) > 1 else np.full(length, np.nan)
    return np.arange(1, length + 1), mean, sem
