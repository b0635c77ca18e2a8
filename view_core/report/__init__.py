"""Campaign reports: paper-style figures (PNG, PDF) and ``report.md`` / ``report.html`` from a results database.

- ``write_report(db_path, out_dir)`` -> ``ReportFiles``: everything, for every campaign in the database.
- ``load_campaigns(db_path)`` -> ``CampaignData`` (spec, rows, ``CellSummary`` per cell).
- ``stats``: ``wilson``, ``mean_sem``, ``summarize``, ``percent_change``, ``learning_curve``.
- ``claims``: ``claim_rows`` / ``claims_markdown``: the paper's claims, each decided by a fixed rule, for the paper's
  VIEW arm and viewil's (``python -m view_core.report.claims DB`` prints the table).
- ``paired``: ``paired_differences``: each variant against the spec's first on the same trials (the ablation table).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from view_core.report.data import CampaignData, load_campaigns
from view_core.report.stats import CellSummary, learning_curve, mean_sem, percent_change, summarize, wilson

__all__ = [
    "CampaignData",
    "CellSummary",
    "ClaimRow",
    "ReportFiles",
    "claim_rows",
    "claims_markdown",
    "learning_curve",
    "load_campaigns",
    "mean_sem",
    "percent_change",
    "summarize",
    "wilson",
    "write_report",
]


_CLAIMS = ("ClaimRow", "claim_rows", "claims_markdown")


def __getattr__(name: str) -> Any:
    # lazily, so that ``python -m view_core.report.claims`` does not find its module already imported
    if name in _CLAIMS:
        from view_core.report import claims

        return getattr(claims, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class ReportFiles:
    markdown: Path
    html: Path
    figures: dict[str, dict[str, list[Path]]] = field(default_factory=dict)

    def all(self) -> list[Path]:
        paths = [self.markdown, self.html]
        for kinds in self.figures.values():
            for files in kinds.values():
                paths.extend(files)
        return paths


def write_report(db_path: str | Path, out_dir: str | Path, *, campaign: str | None = None) -> ReportFiles:
    """Draw every campaign's figures into ``out_dir`` and write ``report.md`` and ``report.html`` beside them."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    from view_core.report.document import build_blocks, render_html, render_markdown
    from view_core.report.figures import draw_figures

    out = Path(out_dir)
    datas = load_campaigns(db_path, campaign=campaign)  # first: a database that cannot be read creates nothing
    out.mkdir(parents=True, exist_ok=True)
    figures = {d.name: draw_figures(d, out) for d in datas}
    blocks = build_blocks(datas, figures, db_path=Path(db_path), out=out)
    md, page = out / "report.md", out / "report.html"
    md.write_text(render_markdown(blocks), encoding="utf-8")
    page.write_text(render_html(blocks), encoding="utf-8")
    return ReportFiles(markdown=md, html=page, figures=figures)
