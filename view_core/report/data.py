"""Load what a report needs about each campaign in a results database (opened read-only: ``ResultReader``).

Names read from the database (campaign, variants) are checked before they can become file names.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

from view_core.campaign.grid import MAIN, cells
from view_core.campaign.rows import ArtifactRow, CampaignRow, GraspAgreementRow, RolloutRow, RunRow, TrialRow
from view_core.campaign.spec import CampaignSpec
from view_core.campaign.store import ResultReader
from view_core.errors import ConfigError
from view_core.report.stats import CellSummary, summarize

__all__ = ["CampaignData", "load_campaigns", "safe_name"]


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
    #: the camera observer's grasp signal against the physics judge, per variant and task (main stage)
    grasp: list[GraspAgreementRow]

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def expected(self) -> dict[str, int]:
        return self.row.expected

    def main(self) -> list[CellSummary]:
        return [s for s in self.summaries if s.stage == MAIN]


#: what a campaign or variant name read from a database must look like before it becomes part of a file name
SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")


def safe_name(db_path: Path, what: str, name: str) -> str:
    """``name`` when it is safe as (part of) a file name; ConfigError naming the database otherwise."""
    if not SAFE_NAME.match(name) or ".." in name:
        raise ConfigError(
            f"{db_path}: {what} {name!r} cannot name a report file (letters, digits, '_', '.', '-' only)",
            source=str(db_path),
            key=what,
        )
    return name


def _spec_from_row(db_path: Path, row: CampaignRow) -> CampaignSpec:
    try:
        data = json.loads(row.spec_json)
        spec = CampaignSpec.model_validate({**data, "source": row.source, "text": row.spec_toml})
    except (ValueError, TypeError) as exc:
        raise ConfigError(
            f"{db_path}: campaign {row.name!r}: the stored spec cannot be read ({(str(exc).splitlines() or [''])[0]})",
            source=str(db_path),
            key="campaign",
        ) from exc
    safe_name(db_path, "campaign", spec.name)
    for variant in spec.variants:
        safe_name(db_path, "variant", variant)
    return spec


def load_campaigns(db_path: str | Path, *, campaign: str | None = None, rollouts: bool = True) -> list[CampaignData]:
    """Every campaign in the database (or the one named), with its trials, rollouts, runs and summaries."""
    db_path = Path(db_path)
    out = []
    with ResultReader(db_path) as store:
        rows = store.campaigns()
        if campaign is not None:
            rows = [r for r in rows if r.name == campaign]
            if not rows:
                names = ", ".join(r.name for r in store.campaigns()) or "none"
                raise ConfigError(
                    f"{db_path}: no campaign {campaign!r}; it holds {names}", source=str(db_path), key="campaign"
                )
        for row in rows:
            spec = _spec_from_row(db_path, row)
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
                    grasp=store.grasp_agreement(row.id, stage=MAIN, by_task=True),
                )
            )
    return out
