"""Export the results database to CSV or Parquet, for pandas users.

``trials``: one row per trial, with the campaign name and the grid cell's axes as columns (``axis_<name>``);
``rollouts``: one row per rollout with its trial's identity. Parquet needs pyarrow (``pip install 'viewil[dev]'``).
"""

from __future__ import annotations

import csv
from dataclasses import asdict
from pathlib import Path
from typing import Any, Literal

from view_core.campaign.store import ResultReader
from view_core.errors import ConfigError

__all__ = ["export", "table_rows"]

Table = Literal["trials", "rollouts"]
#: wide JSON columns left out of the trials export (waypoints live in the database; configs are summarised)
_DROP = ("waypoints_json",)


def table_rows(store: ResultReader, table: Table, campaign: str | None = None) -> list[dict[str, Any]]:
    """Rows of ``table`` as flat dicts, columns in the database's order (the cell's axes expanded for trials)."""
    ids = {c.id: c.name for c in store.campaigns()}
    cid = None
    if campaign is not None:
        cid = next((i for i, n in ids.items() if n == campaign), None)
        if cid is None:
            raise ConfigError(
                f"{store.path}: no campaign {campaign!r}; it holds {', '.join(ids.values()) or 'none'}",
                source=str(store.path),
                key="campaign",
            )
    if table == "rollouts":
        return [asdict(r) for r in store.rollouts(cid)]
    rows = []
    for row in store.trials(cid):
        out: dict[str, Any] = {"campaign": ids[row.campaign_id]}
        out.update((key, value) for key, value in asdict(row).items() if key not in _DROP)
        out.update((f"axis_{axis}", value) for axis, value in row.cell.items())
        rows.append(out)
    return rows


def export(db_path: str | Path, out: str | Path, *, table: Table = "trials", campaign: str | None = None) -> int:
    """Write ``table`` to ``out`` (format from its suffix: .csv or .parquet); returns the number of rows."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise ConfigError(f"--out {out}: expected a .csv or .parquet file name, got suffix {out.suffix!r}", key="out")
    if table not in ("trials", "rollouts"):
        raise ConfigError(f"--table: expected trials or rollouts, got {table!r}", key="table")
    with ResultReader(db_path) as store:  # read-only: an export never changes the database
        rows = table_rows(store, table, campaign)
    columns: list[str] = []
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    out.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".csv":
        with out.open("w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(rows)
        return len(rows)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise ConfigError(
            "pyarrow is needed to write Parquet: pip install pyarrow (or 'viewil[dev]')", key="out"
        ) from exc
    data = {c: [r.get(c) for r in rows] for c in columns}
    pq.write_table(pa.table(data), out)
    return len(rows)
