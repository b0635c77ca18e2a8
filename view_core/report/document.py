"""``report.md`` and ``report.html``: tables and metadata of every campaign, around the figures.

The document is first built as a list of blocks (heading, paragraph, table, image, code), then rendered to both
formats, so the two always say the same thing.
"""

from __future__ import annotations

import datetime as dt
import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from view_core.campaign.grid import TRAIN, format_value
from view_core.report.claims import Interval, claims_table, has_paper_campaigns
from view_core.report.data import CampaignData
from view_core.report.paired import paired_differences
from view_core.report.stats import CellSummary, mean_sem, percent_change

__all__ = ["Block", "build_blocks", "render_markdown", "render_html"]


@dataclass(frozen=True)
class Block:
    kind: str  # h1 h2 h3 p table img code
    text: str = ""
    headers: list[str] = field(default_factory=list)
    rows: list[list[str]] = field(default_factory=list)
    lang: str = ""


def _num(x: float, fmt: str = ".1f") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _pm(mean: float, sem: float) -> str:
    if math.isnan(mean):
        return "-"
    return f"{mean:.1f} ± {sem:.1f}" if not math.isnan(sem) else f"{mean:.1f}"


def _when(ts: float | None) -> str:
    return "-" if ts is None else dt.datetime.fromtimestamp(ts).strftime("%Y-%m-%d %H:%M:%S")


def _cell_table(rows: list[CellSummary], axes: list[str]) -> Block:
    headers = [
        "variant",
        *axes,
        "trials",
        "solved",
        "success rate [95% CI]",
        "rollouts",
        "rollouts (solved)",
        "grasp / task",
        "wall s / trial",
        "errors",
    ]
    body = []
    for s in rows:
        body.append(
            [
                s.label,
                *[format_value(s.cell.get(a, "-")) for a in axes],
                str(s.trials),
                str(s.successes),
                f"{100 * s.rate:.0f}% [{100 * s.rate_lo:.0f}, {100 * s.rate_hi:.0f}]",
                _pm(s.rollouts_mean, s.rollouts_sem),
                _pm(s.solved_rollouts_mean, s.solved_rollouts_sem),
                f"{_num(s.grasp_rollouts_mean)} / {_num(s.task_rollouts_mean)}",
                _num(s.wall_mean_s, ".2f"),
                str(s.errors),
            ]
        )
    return Block("table", headers=headers, rows=body)


def _change_table(data: CampaignData) -> Block | None:
    compare = data.spec.report.compare
    if not compare:
        return None
    base, treat = compare
    rows = data.main()
    body = []
    for b in (s for s in rows if s.variant == base):
        t = next((s for s in rows if s.variant == treat and s.cell == b.cell), None)
        if t is None:
            continue
        change = percent_change(b.rollouts_mean, t.rollouts_mean)
        body.append(
            [
                ", ".join(f"{k}={format_value(v)}" for k, v in b.cell.items()) or "-",
                _pm(b.rollouts_mean, b.rollouts_sem),
                _pm(t.rollouts_mean, t.rollouts_sem),
                "-" if math.isnan(change) else f"{change:+.1f}%",
                f"{100 * b.rate:.0f}% → {100 * t.rate:.0f}%",
            ]
        )
    labels = [data.spec.variant_label(base), data.spec.variant_label(treat)]
    return Block(
        "table", headers=["cell", f"rollouts: {labels[0]}", f"rollouts: {labels[1]}", "change", "success"], rows=body
    )


def _fits_table(data: CampaignData) -> Block | None:
    """One row per residual fit (a study with ``residual.fits`` > 1 and ``[report] compare``): its training data and
    the rollouts of the evaluation trials that used it, against the baseline's on the same trials.
    """
    compare = data.spec.report.compare
    residual = data.spec.residual
    if not compare or residual is None or residual.fits < 2:
        return None
    base, treat = compare
    main = [t for t in data.trials if t.stage != TRAIN and t.status == "done" and t.rollouts is not None]
    baseline = {
        (json.dumps(t.cell, sort_keys=True), t.trial_index): float(t.rollouts or 0) for t in main if t.variant == base
    }
    body = []
    for art in sorted(data.artifacts, key=lambda a: (a.meta.get("fit_index", 0), a.created_at)):
        used = [t for t in main if t.variant == treat and art.sha256 in t.config_json]
        mine = [float(t.rollouts or 0) for t in used]
        theirs = [
            b
            for b in (baseline.get((json.dumps(t.cell, sort_keys=True), t.trial_index)) for t in used)
            if b is not None
        ]
        m, se = mean_sem(mine)
        change = percent_change(sum(theirs) / len(theirs), m) if theirs and len(theirs) == len(mine) else math.nan
        meta = art.meta
        body.append(
            [
                str(meta.get("fit_index", 0)),
                f"`{art.sha256[:12]}`",
                f"{meta.get('used', '-')} / {meta.get('trials', '-')}",
                str(meta.get("pairs", "-")),
                _num(meta.get("prior_error_m", math.nan), ".3f"),
                str(len(mine)),
                _pm(m, se),
                "-" if math.isnan(change) else f"{change:+.1f}%",
            ]
        )
    headers = [
        "fit",
        "model",
        "solved / training trials",
        "pairs",
        "prior error, m",
        "trials",
        f"rollouts: {data.spec.variant_label(treat)}",
        f"vs {data.spec.variant_label(base)}",
    ]
    return Block("table", headers=headers, rows=body)


def _signed(iv: Interval, unit: str = "") -> str:
    if not iv.defined:
        return "-"
    return f"{iv.value:+.1f}{unit} [{iv.lo:+.1f}, {iv.hi:+.1f}]"


def _paired_blocks(data: CampaignData) -> list[Block]:
    """Each variant against the spec's first, trial by trial (``view_core.report.paired``)."""
    rows = paired_differences(data)
    if not rows:
        return []
    spec = data.spec
    base = spec.variant_label(next(iter(spec.variants)))
    body = [[r.label, r.group, str(r.pairs), _signed(r.success_pp, " pp"), _signed(r.rollouts)] for r in rows]
    note = (
        f"Each variant minus {base} on the same trials (same cell and trial index, so the same scene and distorted "
        "prior): the mean per-trial difference with its normal 95% interval, pooled over every axis but the x axis."
    )
    return [
        Block("h3", f"Against {base}, trial by trial"),
        Block("p", note),
        Block("table", headers=["variant", "cells", "pairs", "success", "rollouts"], rows=body),
    ]


def _grasp_table(data: CampaignData) -> Block | None:
    """The camera observer's grasp signal against the physics judge, for the variants that have one."""
    order = {v: k for k, v in enumerate(data.spec.variants)}
    rows = sorted((r for r in data.grasp if r.with_vision), key=lambda r: (order.get(r.variant, len(order)), r.task))
    if not rows:
        return None
    body = [
        [
            data.spec.variant_label(r.variant),
            r.task or "all",
            str(r.with_vision),
            str(r.agree),
            str(r.vision_only),
            str(r.physics_only),
            f"{100 * (r.agreement or 0.0):.1f}%",
            f"{r.occluded_rows} in {r.occluded_rollouts}",
        ]
        for r in rows
    ]
    headers = [
        "variant",
        "task",
        "rollouts",
        "agree",
        "vision held, physics not",
        "physics held, vision not",
        "agreement",
        "occluded rows (in rollouts)",
    ]
    return Block("table", headers=headers, rows=body)


def _errors(data: CampaignData, limit: int = 10) -> list[Block]:
    failed = [t for t in data.trials if t.status == "failed"]
    if not failed:
        return []
    body = [[t.key, str(t.attempts), (t.error or "").splitlines()[0][:200]] for t in failed[:limit]]
    more = f" (first {limit} of {len(failed)})" if len(failed) > limit else ""
    return [Block("h3", f"Errored trials{more}"), Block("table", headers=["trial", "attempts", "error"], rows=body)]


def _run_note(status: str, reason: str | None, extension: dict[str, object] | None) -> str:
    from view_core.campaign.driver import describe_extension

    parts = [status if not reason else f"{status}: {reason}"]
    if extension:
        parts.append(f"extension: {describe_extension(dict(extension))}")
    return "; ".join(parts)


def _runs_table(data: CampaignData) -> Block:
    body = []
    for r in data.runs:
        meta = r.meta
        body.append(
            [
                str(r.id),
                r.backend,
                str(r.workers or "-"),
                meta.get("machine", {}).get("host", "?"),
                _when(r.started_at),
                _num(r.wall_s, ".1f") if r.wall_s is not None else "-",
                str(r.trials_done),
                str(r.trials_failed),
                _run_note(r.status, r.reason, r.extension),
            ]
        )
    return Block(
        "table",
        headers=["run", "backend", "workers", "host", "started", "wall s", "done", "failed", "status"],
        rows=body,
    )


def _campaign_blocks(data: CampaignData, figures: dict[str, list[Path]], out: Path) -> list[Block]:
    spec = data.spec
    c = spec.campaign
    blocks = [Block("h2", f"Campaign `{spec.name}`")]
    if c.description:
        blocks.append(Block("p", c.description))
    counts: dict[str, int] = {}
    for t in data.trials:
        counts[t.status] = counts.get(t.status, 0) + 1
    expected = sum(data.expected.values())
    blocks.append(
        Block(
            "p",
            (
                f"{counts.get('done', 0)} trials done, {counts.get('failed', 0)} errored, of {expected} planned; "
                f"{c.trials} per cell, campaign seed {c.seed}, seeds shared by every variant and derived from "
                f"(stage, {', '.join(spec.seed_axes()) or 'no axis'}, trial index); "
                f"per-trial timeout {c.timeout_s:g} s, {c.retries} retries."
            ),
        )
    )
    for kind in ("summary", "change", "learning"):
        if kind in figures:
            png, pdf = figures[kind]
            blocks.append(Block("img", str(png.relative_to(out)), rows=[[str(pdf.relative_to(out))]]))
    axes = list(spec.axes)
    main = data.main()
    if main:
        blocks += [Block("h3", "Results"), _cell_table(main, axes)]
    change = _change_table(data)
    if change is not None and change.rows:
        blocks += [Block("h3", "Change in rollouts"), change]
    blocks += _paired_blocks(data)
    grasp = _grasp_table(data)
    if grasp is not None:
        blocks += [
            Block("h3", "Vision grasp signal against the physics judge"),
            Block(
                "p",
                "Rollouts of the camera observer's variants: its grasp signal (what the explorer was told) beside "
                "the simulator's holding at the same row, which only evaluates; occluded rows are waypoints where "
                "the camera did not see the object.",
            ),
            grasp,
        ]
    train = [s for s in data.summaries if s.stage == TRAIN]
    if train:
        blocks += [Block("h3", "Residual training stage"), _cell_table(train, axes)]
    fits = _fits_table(data)
    if fits is not None:
        blocks += [
            Block("h3", "Residual fits"),
            Block(
                "p",
                "Each fit is a residual trained on its own training trials; evaluation trial i used fit i % fits. "
                "Rollouts over every cell, beside the baseline on the same cells and trial indices.",
            ),
            fits,
        ]
    for art in data.artifacts:
        meta = art.meta
        stats = {k: v for k, v in meta.items() if k not in ("stats",)}
        users = sum(1 for t in data.trials if t.stage != TRAIN and art.sha256 in t.config_json)
        blocks.append(
            Block(
                "p",
                f"Artifact `{art.name}` sha256 `{art.sha256}`: `{art.path}` in the run folder, used by {users} "
                "evaluation trials",
            )
        )
        blocks.append(
            Block("code", json.dumps({**stats, "fit": meta.get("stats")}, indent=2, sort_keys=True), lang="json")
        )
    blocks += _errors(data)
    blocks += [Block("h3", "Runs"), _runs_table(data)]
    blocks += [Block("h3", "Spec"), Block("code", spec.text or json.dumps(spec.to_json(), indent=2), lang="toml")]
    return blocks


def _environment(datas: list[CampaignData]) -> list[Block]:
    metas = [r.meta for d in datas for r in d.runs]
    if not metas:
        return []
    last = metas[-1]
    blocks = [Block("h2", "Environment (latest run)")]
    machine = last.get("machine", {})
    blocks.append(Block("table", headers=["machine", ""], rows=[[k, str(v)] for k, v in machine.items()]))
    vers = last.get("versions", {})
    blocks.append(Block("table", headers=["package", "version"], rows=[[k, str(v)] for k, v in vers.items()]))
    if last.get("argv"):
        blocks.append(Block("code", " ".join(last["argv"]), lang="sh"))
    return blocks


def _claims_blocks(datas: list[CampaignData]) -> list[Block]:
    """The "Paper claims" section, when the database holds a paper-study campaign."""
    if not has_paper_campaigns(datas):
        return []
    headers, rows = claims_table(datas)
    note = (
        "Each claim's rule is fixed in `view_core/report/claims.py`, not tuned to results; intervals are 95% "
        "(Wilson for a success rate, Newcombe's hybrid score for a difference of rates, Welch with the normal "
        "approximation for a difference of mean rollouts, a seeded percentile bootstrap for a percent change). "
        "Paper arm: the `view*` variants; viewil: the `viewil*` variants; 'not measured': the campaign or variant "
        "is not in this database (or has too few trials for an interval)."
    )
    return [Block("h2", "Paper claims"), Block("table", headers=headers, rows=rows), Block("p", note)]


def build_blocks(
    datas: list[CampaignData], figures: dict[str, dict[str, list[Path]]], *, db_path: Path, out: Path
) -> list[Block]:
    blocks = [
        Block("h1", "viewil campaign report"),
        Block(
            "p",
            (
                f"From `{db_path}`, generated {dt.datetime.now().strftime('%Y-%m-%d %H:%M')}. "
                "Success rate: trials whose explorer converged and whose physics agreed, over all trials "
                "(an errored trial counts as unsolved), with the 95% Wilson interval. "
                "Rollouts: executed rollouts per trial (the first prior replay included; a trial that ran out "
                "of budget counts its whole budget), mean ± standard error over the trials that ran; "
                "'rollouts (solved)' over the solved ones only."
            ),
        ),
    ]
    blocks += _claims_blocks(datas)
    for data in datas:
        blocks += _campaign_blocks(data, figures.get(data.name, {}), out)
    return blocks + _environment(datas)


# rendering -------------------------------------------------------------------------------------------------------
def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_markdown(blocks: list[Block]) -> str:
    parts = []
    for b in blocks:
        if b.kind in ("h1", "h2", "h3"):
            parts.append("#" * int(b.kind[1]) + " " + b.text)
        elif b.kind == "p":
            parts.append(b.text)
        elif b.kind == "table":
            lines = [
                "| " + " | ".join(_md_cell(h) for h in b.headers) + " |",
                "|" + "|".join(" --- " for _ in b.headers) + "|",
            ]
            lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in b.rows]
            parts.append("\n".join(lines))
        elif b.kind == "img":
            pdf = b.rows[0][0] if b.rows else ""
            parts.append(f"![{b.text}]({b.text})" + (f"  \n([PDF]({pdf}))" if pdf else ""))
        elif b.kind == "code":
            parts.append(f"```{b.lang}\n{b.text.rstrip()}\n```")
    return "\n\n".join(parts) + "\n"


def _inline(text: str) -> str:
    """Escape, then turn `code` spans into <code>."""
    out, code = [], False
    for piece in html.escape(text).split("`"):
        out.append(f"<code>{piece}</code>" if code else piece)
        code = not code
    return "".join(out)


_CSS = (
    "body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}"
    "table{border-collapse:collapse;margin:.5em 0 1.5em;font-size:.9em}"
    "th,td{border:1px solid #ccc;padding:.25em .6em;text-align:left}th{background:#f3f3f3}"
    "pre{background:#f7f7f7;padding:.8em;overflow-x:auto;font-size:.85em}img{max-width:100%}"
)


def render_html(blocks: list[Block], *, title: str = "viewil campaign report") -> str:
    parts = [
        f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{_CSS}</style></head><body>"
    ]
    for b in blocks:
        if b.kind in ("h1", "h2", "h3"):
            parts.append(f"<{b.kind}>{_inline(b.text)}</{b.kind}>")
        elif b.kind == "p":
            parts.append(f"<p>{_inline(b.text)}</p>")
        elif b.kind == "table":
            head = "".join(f"<th>{html.escape(h)}</th>" for h in b.headers)
            body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in b.rows)
            parts.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif b.kind == "img":
            pdf = b.rows[0][0] if b.rows else ""
            link = f" <a href='{html.escape(pdf)}'>PDF</a>" if pdf else ""
            parts.append(
                f"<figure><img src='{html.escape(b.text)}' alt='{html.escape(b.text)}'>"
                f"<figcaption>{html.escape(b.text)}{link}</figcaption></figure>"
            )
        elif b.kind == "code":
            parts.append(f"<pre><code>{html.escape(b.text.rstrip())}</code></pre>")
    parts.append("</body></html>\n")
    return "\n".join(parts)
