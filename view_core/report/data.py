"""Load what a report needs about each campaign in a results database."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from view_core.campaign.grid import MAIN, cells
from view_core.campaign.rows import ArtifactRow, CampaignRow, RolloutRow, RunRow, TrialRow
from view_core.campaign.spec import CampaignSpec
from view_core.campaign.store import ResultStore
from view_core.errors import ConfigError
from view_core.report.stats import CellSummary, summarize

__all__ = ["CampaignData", "load_campaigns"]


@dataclass(frozen=True, kw_only=True)
class CampaignData:
    """One campaign's spec, rows and summaries."""

    spec: CampaignSpec
    row: CampaignRow
    trials: list[TrialRow]
    rollouts: list[RolloutRow]
    runs: list[RunRow]
    artifacts: list[ArtifactRow]
    summaries: list[CellSummary]

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def expected(self) -> dict[str, int]:
        return self.row.expected

    def main(self) -> list[CellSummary]:
        return [s for s in self.summaries if s.stage == MAIN]


def _spec_from_row(row: CampaignRow) -> CampaignSpec:
    data = json.loads(row.spec_json)
    return CampaignSpec.model_validate({**data, "source": row.source, "text": row.spec_toml})


def load_campaigns(db_path: str | Path, *, campaign: str | None = None, rollouts: bool = True) -> list[CampaignData]:
    """Every campaign in the database (or the one named), with its trials, rollouts, runs and summaries."""
    db_path = Path(db_path)
    if not db_path.exists():
        raise ConfigError(f"--db {db_path}: no such results database", source=str(db_path), key="db")
    out = []
    with ResultStore(db_path) as store:
        rows = store.campaigns()
        if campaign is not None:
            rows = [r for r in rows if r.name == campaign]
            if not rows:
                names = ", ".join(r.name for r in store.campaigns()) or "none"
                raise ConfigError(
                    f"{db_path}: no campaign {campaign!r}; it holds {names}", source=str(db_path), key="campaign"
                )
        for row in rows:
            spec = _spec_from_row(row)
            trials = store.trials(row.id)
            summaries = summarize(
                trials,
                variant_order=list(spec.variants),
                cell_order=cells(spec),
                labels={v: spec.variant_label(v) for v in spec.variants},
            )
            out.append(
                CampaignData(
                    spec=spec,
                    row=row,
                    trials=trials,
                    rollouts=store.rollouts(row.id, stage=MAIN) if rollouts else [],
                    runs=store.runs(row.id),
                    artifacts=store.artifacts(row.id),
                    summaries=summaries,
                )
            )
    return out
