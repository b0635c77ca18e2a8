"""Paper-style figures of a campaign (matplotlib, Agg; PNG and PDF).

- ``summary``: mean rollouts per task and variant with SEM bars, and the success rate with its 95% Wilson interval
  and the >80% band shaded (the paper's Figs. 5-8). Grouped bars by the ``[report] facet`` axis; with ``[report] x``
  (the noise study) lines against that axis instead. With more series than ``PALETTE`` has colours (an ablation
  such as the departures study), lines could not be told apart: one row per series instead, a panel per facet
  value and measure, a marker per ``x`` value.
- ``change``: with ``[report] compare = [baseline, treatment]``, both arms' rollouts and the percentage change
  (the residual study).
- ``learning``: best reward so far vs rollout (a rollout's reward: the mean of its per-waypoint rewards), mean +- SEM
  over trials, one panel per facet value.

Figures are built on ``matplotlib.figure.Figure`` directly (no pyplot state), so drawing is safe in any process.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from view_core.campaign.grid import format_value
from view_core.campaign.rows import RolloutRow
from view_core.errors import ConfigError
from view_core.report.data import CampaignData
from view_core.report.stats import CellSummary, learning_curve, percent_change

__all__ = ["draw_figures", "rollout_score", "summary_layout", "PALETTE"]

#: Okabe-Ito, readable in greyscale and by colour-blind readers
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")
LINESTYLES = ("-", "--", ":", "-.")
MARKERS = ("o", "s", "^", "D", "v", "P")
_STYLE: dict[str, Any] = {
    "font.size": 8,
    "axes.titlesize": 9,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "axes.grid.axis": "y",
    "grid.alpha": 0.3,
    "savefig.bbox": "tight",
}
SUCCESS_BAND = 80.0
#: height of one legend entry at ``legend.fontsize`` 7 with matplotlib's default spacing, inches; a figure with a
#: legend beside it is at least that tall per entry, plus room for its title, so the legend never reaches the title
_LEGEND_ENTRY_IN = 0.15
_TITLE_ROOM_IN = 0.6


def _height_for(entries: int, minimum_in: float) -> float:
    """A figure's height, inches: ``minimum_in``, or taller so a legend of ``entries`` beside it clears the title."""
    return max(minimum_in, entries * _LEGEND_ENTRY_IN + _TITLE_ROOM_IN)


@contextmanager
def _style() -> Iterator[None]:
    with matplotlib.rc_context(_STYLE):  # type: ignore[arg-type]
        yield


def _facet(spec: Any, s: CellSummary) -> str:
    facet = spec.report.facet
    return s.label if facet == "variant" else format_value(s.cell.get(facet, "-"))


def _series(spec: Any, s: CellSummary, *, skip: tuple[str, ...]) -> str:
    extra = [f"{k}={format_value(v)}" for k, v in s.cell.items() if k not in skip]
    parts = ([] if spec.report.facet == "variant" else [s.label]) + extra
    return ", ".join(parts) or s.label


def _ordered(values: list[str]) -> list[str]:
    return list(dict.fromkeys(values))


def _save(fig: Figure, out: Path, stem: str) -> list[Path]:
    paths = [out / f"{stem}.png", out / f"{stem}.pdf"]
    root = out.resolve()
    for path in paths:  # names come from the database: never write outside the output folder
        if "/" in stem or "\\" in stem or path.resolve().parent != root:
            raise ConfigError(f"report figure {stem!r} would be written outside {out}", source=str(out), key="out")
    fig.savefig(paths[0], dpi=200)
    fig.savefig(paths[1])
    return paths


def _nan0(x: float) -> float:
    return 0.0 if math.isnan(x) else x


def _rate_errors(cells: list[CellSummary]) -> list[list[float]]:
    """[below, above]: each cell's Wilson interval around its success rate, percentage points (error-bar form)."""
    return [[100 * max(0.0, s.rate - s.rate_lo) for s in cells], [100 * max(0.0, s.rate_hi - s.rate) for s in cells]]


def _bars(data: CampaignData, out: Path) -> list[Path]:
    spec, rows = data.spec, data.main()
    facets = _ordered([_facet(spec, s) for s in rows])
    skip = (spec.report.facet,)
    series = _ordered([_series(spec, s, skip=skip) for s in rows])
    width_in = max(6.5, 0.6 * len(facets) * max(1, len(series)) + 3.5)
    fig = Figure(figsize=(width_in, _height_for(len(series) + 1, 2.8)), layout="constrained")
    ax_r, ax_s = fig.subplots(1, 2)
    width = 0.8 / max(1, len(series))
    for j, name in enumerate(series):
        xs, rm, rs, sr, cells = [], [], [], [], []
        for i, f in enumerate(facets):
            hit = [s for s in rows if _facet(spec, s) == f and _series(spec, s, skip=skip) == name]
            if not hit:
                continue
            s = hit[0]
            xs.append(i + (j - (len(series) - 1) / 2) * width)
            rm.append(s.rollouts_mean)  # NaN (no trial ran) draws no bar
            rs.append(_nan0(s.rollouts_sem))
            sr.append(100 * s.rate)
            cells.append(s)
        colour = PALETTE[j % len(PALETTE)]
        ax_r.bar(xs, rm, width, yerr=rs, capsize=2, color=colour, label=name, error_kw={"lw": 0.8})
        ax_s.bar(xs, sr, width, yerr=_rate_errors(cells), capsize=2, color=colour, label=name, error_kw={"lw": 0.8})
    for ax in (ax_r, ax_s):
        ax.set_xticks(range(len(facets)), facets)
        ax.set_xlabel(spec.report.facet)
    ax_r.set_ylabel("rollouts to converge (mean ± SEM)")
    ax_s.set_ylabel("success rate (%), 95% Wilson")
    ax_s.set_ylim(0, 105)
    ax_s.axhspan(SUCCESS_BAND, 100, color=PALETTE[2], alpha=0.12, lw=0, label=f"> {SUCCESS_BAND:.0f}% success")
    fig.legend(*ax_s.get_legend_handles_labels(), loc="outside right center", frameon=False)
    fig.suptitle(spec.report.title or f"{spec.name}: rollouts and success", fontsize=9)
    return _save(fig, out, f"{spec.name}-summary")


def _lines(data: CampaignData, out: Path) -> list[Path]:
    spec, rows = data.spec, data.main()
    x_axis = spec.report.x
    assert x_axis is not None
    facets = _ordered([_facet(spec, s) for s in rows])
    skip = (spec.report.facet, x_axis)
    series = _ordered([_series(spec, s, skip=skip) for s in rows])
    fig = Figure(figsize=(7.0, _height_for(len(facets) * len(series), 4.6)), layout="constrained")
    ax_r, ax_s = fig.subplots(2, 1, sharex=True)
    for i, f in enumerate(facets):
        for j, name in enumerate(series):
            hit = sorted(
                (s for s in rows if _facet(spec, s) == f and _series(spec, s, skip=skip) == name),
                key=lambda s: float(s.cell[x_axis]),
            )
            if not hit:
                continue
            xs = [float(s.cell[x_axis]) for s in hit]
            style = {
                "color": PALETTE[i % len(PALETTE)],
                "ls": LINESTYLES[j % len(LINESTYLES)],
                "marker": MARKERS[j % len(MARKERS)],
                "ms": 3.5,
                "lw": 1.2,
                "capsize": 2,
            }
            label = f"{f} · {name}" if len(series) > 1 else f
            ax_r.errorbar(
                xs,
                [s.rollouts_mean for s in hit],  # NaN where no trial ran: a gap, not a zero
                yerr=[_nan0(s.rollouts_sem) for s in hit],
                label=label,
                **style,
            )
            ax_s.errorbar(
                xs,
                [100 * s.rate for s in hit],
                yerr=_rate_errors(hit),
                label=label,
                **style,
            )
    ax_r.set_ylabel("rollouts (mean ± SEM)")
    ax_s.set_ylabel("success rate (%)")
    ax_s.set_ylim(0, 105)
    ax_s.axhspan(SUCCESS_BAND, 100, color=PALETTE[2], alpha=0.12, lw=0)
    ax_s.set_xlabel(x_axis)
    ax_s.set_xticks(sorted({float(s.cell[x_axis]) for s in rows}))
    fig.legend(*ax_r.get_legend_handles_labels(), loc="outside right center", frameon=False)
    fig.suptitle(spec.report.title or f"{spec.name}: rollouts and success vs {x_axis}", fontsize=9)
    return _save(fig, out, f"{spec.name}-summary")


def _dots(data: CampaignData, out: Path) -> list[Path]:
    """The summary of many series: a row per series, a (rollouts, success) pair of panels per facet value."""
    spec, rows = data.spec, data.main()
    x_axis = spec.report.x
    assert x_axis is not None
    facets = _ordered([_facet(spec, s) for s in rows])
    skip = (spec.report.facet, x_axis)
    series = _ordered([_series(spec, s, skip=skip) for s in rows])
    xs = sorted({float(s.cell[x_axis]) for s in rows})
    n = len(series)
    fig = Figure(figsize=(1.7 * 2 * len(facets) + 3.5, 0.22 * n + 1.4), layout="constrained")
    axes = np.atleast_2d(fig.subplots(1, 2 * len(facets), sharey=True))[0]
    offsets = (np.arange(len(xs)) - (len(xs) - 1) / 2) * min(0.25, 0.8 / max(1, len(xs)))
    for i, f in enumerate(facets):
        ax_r, ax_s = axes[2 * i], axes[2 * i + 1]
        for k, x in enumerate(xs):
            found = {
                _series(spec, s, skip=skip): s for s in rows if _facet(spec, s) == f and float(s.cell[x_axis]) == x
            }
            ys = [j + offsets[k] for j, name in enumerate(series) if name in found]
            hit = [found[name] for name in series if name in found]
            if not hit:
                continue
            style = {"color": PALETTE[k % len(PALETTE)], "marker": MARKERS[k % len(MARKERS)], "ms": 3.5, "ls": ""}
            label = f"{x_axis} = {format_value(x)}"
            ax_r.errorbar(
                [s.rollouts_mean for s in hit], ys, xerr=[_nan0(s.rollouts_sem) for s in hit], label=label, **style
            )
            ax_s.errorbar(
                [100 * s.rate for s in hit],
                ys,
                xerr=_rate_errors(hit),
                label=label,
                **style,
            )
        ax_r.set_title(f"{f}\nrollouts (mean ± SEM)")
        ax_s.set_title(f"{f}\nsuccess (%), 95% Wilson")
        ax_r.set_xlim(left=0)
        ax_s.set_xlim(0, 105)
        ax_s.axvspan(SUCCESS_BAND, 100, color=PALETTE[2], alpha=0.12, lw=0)
        for ax in (ax_r, ax_s):
            ax.grid(True, axis="x", alpha=0.3)
    axes[0].set_yticks(range(n), series)
    axes[0].set_ylim(n - 0.5, -0.5)  # the spec's first series on top
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=len(xs), frameon=False)
    fig.suptitle(spec.report.title or f"{spec.name}: rollouts and success by {x_axis}", fontsize=9)
    return _save(fig, out, f"{spec.name}-summary")


def summary_layout(data: CampaignData) -> Literal["bars", "lines", "rows"]:
    """How the summary figure is drawn: bars without ``[report] x``; against it, lines, or a row per series when
    there are more series than ``PALETTE`` has colours.
    """
    spec = data.spec
    if not spec.report.x:
        return "bars"
    skip = (spec.report.facet, spec.report.x)
    many = len(_ordered([_series(spec, s, skip=skip) for s in data.main()])) > len(PALETTE)
    return "rows" if many else "lines"


def _change(data: CampaignData, out: Path) -> list[Path]:
    spec = data.spec
    assert spec.report.compare is not None
    base, treat = spec.report.compare
    rows = data.main()
    pairs = []
    for b in (s for s in rows if s.variant == base):
        t = next((s for s in rows if s.variant == treat and s.cell == b.cell), None)
        if t is not None:
            pairs.append((b, t))
    fig = Figure(figsize=(max(4.5, 1.3 * len(pairs) + 2.5), 2.8), layout="constrained")
    ax = fig.subplots()
    width = 0.38
    for k, (b, t) in enumerate(pairs):
        for j, s in enumerate((b, t)):
            ax.bar(
                k + (j - 0.5) * width,
                _nan0(s.rollouts_mean),
                width,
                yerr=_nan0(s.rollouts_sem),
                capsize=2,
                color=PALETTE[j],
                label=s.label if k == 0 else None,
                error_kw={"lw": 0.8},
            )
        change = percent_change(b.rollouts_mean, t.rollouts_mean)
        top = max(_nan0(b.rollouts_mean) + _nan0(b.rollouts_sem), _nan0(t.rollouts_mean) + _nan0(t.rollouts_sem))
        if not math.isnan(change):
            ax.annotate(
                f"{change:+.0f}%",
                (k, top),
                ha="center",
                va="bottom",
                fontsize=8,
                fontweight="bold",
                xytext=(0, 3),
                textcoords="offset points",
            )
    ax.set_xticks(range(len(pairs)), [", ".join(format_value(v) for v in b.cell.values()) or "-" for b, _ in pairs])
    ax.set_ylabel("rollouts (mean ± SEM)")
    ax.margins(y=0.15)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=2, frameon=False)
    labels = spec.variant_label(treat), spec.variant_label(base)
    fig.suptitle(f"{spec.name}: change in rollouts, {labels[0]} vs {labels[1]}", fontsize=9)
    return _save(fig, out, f"{spec.name}-change")


def rollout_score(row: RolloutRow) -> float:
    """A rollout's reward for learning curves: its score (the mean reward over the waypoints after the start)."""
    return float(row.score)


def _learning(data: CampaignData, out: Path) -> list[Path] | None:
    spec = data.spec
    if not data.rollouts:
        return None
    labels = {v: spec.variant_label(v) for v in spec.variants}
    per_trial: dict[str, list[float]] = {}
    ident: dict[str, tuple[str, dict[str, Any]]] = {}
    for r in data.rollouts:
        per_trial.setdefault(r.key, []).append(rollout_score(r))
        ident[r.key] = (r.variant, r.cell)
    facet = spec.report.facet
    groups: dict[tuple[str, str], list[list[float]]] = {}
    for key, rewards in per_trial.items():
        variant, cell = ident[key]
        label = labels.get(variant, variant)
        f = label if facet == "variant" else format_value(cell.get(facet, "-"))
        extra = [f"{k}={format_value(v)}" for k, v in cell.items() if k != facet]
        name = ", ".join(([] if facet == "variant" else [label]) + extra)
        groups.setdefault((f, name), []).append(rewards)
    # panels and lines in the spec's order (the rollout rows come in key order)
    order = {value: i for i, value in enumerate(_facet(spec, s) for s in data.main())}
    facets = sorted(_ordered([f for f, _ in groups]), key=lambda f: order.get(f, len(order)))
    rank = {n: i for i, n in enumerate(_ordered([_series(spec, s, skip=(facet,)) for s in data.main()]))}
    names = sorted(_ordered([n for _, n in groups]), key=lambda n: rank.get(n, len(rank)))
    fig = Figure(figsize=(2.6 * len(facets) + 2.2, _height_for(len(names), 2.6)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(facets), sharey=True))
    for ax, f in zip(axes, facets, strict=True):
        for j, name in enumerate(names):
            if (f, name) not in groups:
                continue
            x, mean, sem = learning_curve(groups[(f, name)])
            colour = PALETTE[j % len(PALETTE)]
            # past the palette's last colour the next lines take the next line style (32 looks before any repeats)
            style = LINESTYLES[(j // len(PALETTE)) % len(LINESTYLES)]
            ax.plot(x, mean, color=colour, ls=style, lw=1.2, label=name)
            if not np.all(np.isnan(sem)):
                ax.fill_between(x, mean - sem, mean + sem, color=colour, alpha=0.2, lw=0)
        ax.set_title(f)
        ax.set_xlabel("rollout")
    axes[0].set_ylabel("best mean waypoint reward so far")
    fig.legend(*axes[-1].get_legend_handles_labels(), loc="outside right center", frameon=False)
    fig.suptitle(f"{spec.name}: learning curves (mean ± SEM over trials)", fontsize=9)
    return _save(fig, out, f"{spec.name}-learning")


def draw_figures(data: CampaignData, out: str | Path) -> dict[str, list[Path]]:
    """Draw every figure of one campaign into ``out``; kind -> [png, pdf]. Nothing is drawn without results."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if not data.main():
        return {}
    figures: dict[str, list[Path]] = {}
    with _style():
        draw = {"bars": _bars, "lines": _lines, "rows": _dots}[summary_layout(data)]
        figures["summary"] = draw(data, out)
        if data.spec.report.compare:
            figures["change"] = _change(data, out)
        learning = _learning(data, out)
        if learning:
            figures["learning"] = learning
    return figures
