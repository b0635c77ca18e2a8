"""Each variant against the spec's first variant on the same trials: the ablation table of a report.

A trial's seed never depends on its variant, so the trials of two variants with the same cell and trial index ran
on the same scene and the same distorted prior. The difference is taken per trial and averaged, which separates
arms that two independent means would not (a knock that fails a trial for every arm cancels). Pooled over every
axis but ``[report] x``, per value of it; an errored trial counts as unsolved, and its rollouts are left out.
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass

from view_core.campaign.grid import MAIN, format_value
from view_core.campaign.rows import TrialRow
from view_core.report.claims import Interval, mean_interval
from view_core.report.data import CampaignData

__all__ = ["PairedRow", "paired_differences"]

_RAN = ("done", "failed")


@dataclass(frozen=True, kw_only=True)
class PairedRow:
    """One variant at one value of ``[report] x`` (``group``: "x=value", or "all cells" without x), against the
    baseline: ``pairs`` trials matched by cell and trial index; ``success_pp``: the mean of 100 x (success - the
    baseline's), ``rollouts``: the mean of rollouts - the baseline's over the pairs where both ran, each with its
    normal 95% interval (NaN below two pairs).
    """

    variant: str
    label: str
    group: str
    pairs: int
    success_pp: Interval
    rollouts: Interval


def _key(t: TrialRow) -> tuple[str, int]:
    return json.dumps(t.cell, sort_keys=True), t.trial_index


def paired_differences(data: CampaignData) -> list[PairedRow]:
    """Every other variant against the first one in the spec, in spec order and then in the order of ``x``'s
    values in the spec; [] with one variant.
    """
    spec = data.spec
    variants = list(spec.variants)
    if len(variants) < 2:
        return []
    x = spec.report.x
    by_variant: dict[str, dict[tuple[str, int], TrialRow]] = defaultdict(dict)
    for t in data.trials:
        if t.stage == MAIN and t.status in _RAN:
            by_variant[t.variant][_key(t)] = t
    base = by_variant.get(variants[0], {})
    order = {json.dumps(v): i for i, v in enumerate(spec.axes.get(x, []))} if x is not None else {}
    out = []
    for variant in variants[1:]:
        groups: dict[str, tuple[list[float], list[float]]] = {}  # x's value as JSON ("null" without x)
        for key, t in by_variant.get(variant, {}).items():
            b = base.get(key)
            if b is None:
                continue
            success, rollouts = groups.setdefault(json.dumps(t.cell.get(x) if x else None), ([], []))
            success.append(100.0 * ((t.success or 0) - (b.success or 0)))
            if t.rollouts is not None and b.rollouts is not None:
                rollouts.append(float(t.rollouts - b.rollouts))
        for value in sorted(groups, key=lambda v: order.get(v, len(order))):
            success, rollouts = groups[value]
            out.append(
                PairedRow(
                    variant=variant,
                    label=spec.variant_label(variant),
                    group=f"{x}={format_value(json.loads(value))}" if x else "all cells",
                    pairs=len(success),
                    success_pp=mean_interval(success),
                    rollouts=mean_interval(rollouts),
                )
            )
    return out
