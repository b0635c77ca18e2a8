"""The results database's schema: its tables, its version, the checks that a file is one, and the migrations that
bring an older file up to date.

Versions: 2 added ``runs.status`` / ``reason`` / ``spec_digest`` / ``extension_json``, the lease table and artifacts
keyed by sha256; 3 added ``rollouts.holding_physics`` and ``rollouts.occluded_rows`` (the camera observer's grasp
signal beside the physics judge's, and the waypoints where the camera did not see the object). A version-2 file
is upgraded when a writer (``ResultStore``) opens it: the two nullable columns are added in one transaction, so its
rows, its campaigns' spec digests and its trials' config hashes stay as they were, and its old rollouts read
``None`` there (not recorded). A reader (``ResultReader``) opens a version-2 file as it is, read-only, and reads
``None`` for the columns it lacks. A version-1 file, or one newer than this viewil, is refused.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

from view_core.campaign.rows import ArtifactRow, CampaignRow, LeaseRow, RunRow, TrialRow, column_names
from view_core.errors import ConfigError

__all__ = [
    "SCHEMA",
    "SCHEMA_VERSION",
    "READABLE_VERSIONS",
    "ROLLOUT_COLUMNS",
    "MIGRATIONS",
    "check_tables",
    "migrate",
    "rollout_columns",
    "sql_problem",
    "version_problem",
]

#: 3: rollouts.holding_physics / occluded_rows (module docstring)
SCHEMA_VERSION = 3
#: the versions a reader opens (and a writer upgrades to SCHEMA_VERSION)
READABLE_VERSIONS = (2, 3)

SCHEMA = """
CREATE TABLE IF NOT EXISTS campaigns (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL UNIQUE,
    source TEXT NOT NULL,
    spec_toml TEXT NOT NULL,
    spec_json TEXT NOT NULL,
    spec_digest TEXT NOT NULL,
    seed INTEGER NOT NULL,
    trials_per_cell INTEGER NOT NULL,
    expected_json TEXT NOT NULL,
    created_at REAL NOT NULL,
    updated_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY,
    campaign_id INTEGER NOT NULL REFERENCES campaigns(id),
    backend TEXT NOT NULL,
    workers INTEGER,
    address TEXT,
    started_at REAL NOT NULL,
    finished_at REAL,
    trials_done INTEGER NOT NULL DEFAULT 0,
    trials_failed INTEGER NOT NULL DEFAULT 0,
    wall_s REAL,
    meta_json TEXT NOT NULL,
    status TEXT NOT NULL DEFAULT 'running' CHECK (status IN ('running', 'finished', 'interrupted', 'failed')),
    reason TEXT,
    spec_digest TEXT NOT NULL,
    extension_json TEXT
);
CREATE TABLE IF NOT EXISTS trials (
    id INTEGER PRIMARY KEY,
    campaign_id INTEGER NOT NULL REFERENCES campaigns(id),
    run_id INTEGER REFERENCES runs(id),
    key TEXT NOT NULL,
    stage TEXT NOT NULL,
    variant TEXT NOT NULL,
    label TEXT NOT NULL,
    task TEXT NOT NULL,
    noise_model TEXT NOT NULL,
    noise_std_m REAL NOT NULL,
    compressor TEXT NOT NULL,
    explorer TEXT NOT NULL,
    residual TEXT,
    cell_json TEXT NOT NULL,
    trial_index INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    config_hash TEXT NOT NULL,
    config_json TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('done', 'failed')),
    success INTEGER,
    rollouts INTEGER,
    grasp_rollouts INTEGER,
    task_rollouts INTEGER,
    waypoints INTEGER,
    explorer_done INTEGER,
    physics_success INTEGER,
    physics_reason TEXT,
    object_lost_rollouts INTEGER,
    wall_s REAL,
    attempts INTEGER NOT NULL,
    node TEXT,
    worker_pid INTEGER,
    error TEXT,
    waypoints_json TEXT,
    finished_at REAL NOT NULL,
    UNIQUE (campaign_id, key)
);
CREATE INDEX IF NOT EXISTS trials_by_cell ON trials (campaign_id, stage, variant, task);
CREATE TABLE IF NOT EXISTS rollouts (
    trial_id INTEGER NOT NULL REFERENCES trials(id) ON DELETE CASCADE,
    idx INTEGER NOT NULL,
    subtask INTEGER NOT NULL,
    phase TEXT NOT NULL,
    score REAL NOT NULL,
    rewards_json TEXT NOT NULL,
    positions_json TEXT NOT NULL,
    holding_grasp INTEGER NOT NULL,
    physics_success INTEGER NOT NULL,
    object_lost INTEGER NOT NULL,
    sim_steps INTEGER NOT NULL,
    wall_s REAL NOT NULL,
    holding_physics INTEGER,
    occluded_rows INTEGER,
    PRIMARY KEY (trial_id, idx)
);
CREATE TABLE IF NOT EXISTS artifacts (
    campaign_id INTEGER NOT NULL REFERENCES campaigns(id),
    name TEXT NOT NULL,
    path TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    meta_json TEXT NOT NULL,
    created_at REAL NOT NULL,
    PRIMARY KEY (campaign_id, sha256)
);
CREATE TABLE IF NOT EXISTS lease (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    token TEXT NOT NULL,
    campaign TEXT NOT NULL,
    run_id INTEGER,
    pid INTEGER NOT NULL,
    host TEXT NOT NULL,
    acquired_at REAL NOT NULL,
    heartbeat_at REAL NOT NULL
);
"""

#: the tables whose columns are exactly a row dataclass's fields
ROW_TABLES = {
    "campaigns": CampaignRow,
    "runs": RunRow,
    "trials": TrialRow,
    "artifacts": ArtifactRow,
    "lease": LeaseRow,
}
TABLES = (*ROW_TABLES, "rollouts")
#: the rollouts table's columns at schema version 2 (version 3 appends ADDED_ROLLOUT_COLUMNS)
ROLLOUT_COLUMNS_V2 = (
    "trial_id",
    "idx",
    "subtask",
    "phase",
    "score",
    "rewards_json",
    "positions_json",
    "holding_grasp",
    "physics_success",
    "object_lost",
    "sim_steps",
    "wall_s",
)
ADDED_ROLLOUT_COLUMNS = ("holding_physics", "occluded_rows")
ROLLOUT_COLUMNS = (*ROLLOUT_COLUMNS_V2, *ADDED_ROLLOUT_COLUMNS)

#: version -> the statements that bring a file of that version to the next one
MIGRATIONS: dict[int, tuple[str, ...]] = {
    2: tuple(f"ALTER TABLE rollouts ADD COLUMN {name} INTEGER" for name in ADDED_ROLLOUT_COLUMNS),
}


def version_problem(path: Path, version: int) -> ConfigError:
    """The one-line refusal of a file whose schema version this viewil cannot read."""
    if version < min(READABLE_VERSIONS):
        hint = "it was written by an older viewil: read it with that version, or start a new database (--db)"
    else:
        hint = "it was written by a newer viewil: upgrade viewil, or use another --db"
    lo, hi = min(READABLE_VERSIONS), max(READABLE_VERSIONS)
    return ConfigError(
        f"{path}: results database schema version {version}; this viewil reads versions {lo} to {hi} ({hint})",
        source=str(path),
        key="db",
    )


def sql_problem(path: Path, exc: BaseException) -> ConfigError:
    """An sqlite3 error as the one-line ConfigError naming the file."""
    return ConfigError(
        f"{path}: cannot read it as a viewil results database ({type(exc).__name__}: {str(exc).splitlines()[0]})",
        source=str(path),
        key="db",
    )


def rollout_columns(db: sqlite3.Connection) -> tuple[str, ...]:
    """The rollouts table's columns, in order."""
    return tuple(r[1] for r in db.execute("PRAGMA table_info(rollouts)"))


def check_tables(path: Path, db: sqlite3.Connection, version: int = SCHEMA_VERSION) -> None:
    """Every table the schema of ``version`` names, with exactly its columns (else the file is some other
    database); ConfigError naming the file.
    """
    names = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    missing = [t for t in TABLES if t not in names]
    if missing:
        raise ConfigError(
            f"{path}: not a viewil results database (no table {', '.join(missing)})", source=str(path), key="db"
        )
    expected = {table: tuple(column_names(cls)) for table, cls in ROW_TABLES.items()}
    expected["rollouts"] = ROLLOUT_COLUMNS if version >= 3 else ROLLOUT_COLUMNS_V2
    for table, columns in expected.items():
        have = tuple(r[1] for r in db.execute(f"PRAGMA table_info({table})"))
        if have != columns:
            raise ConfigError(
                f"{path}: not a viewil results database of schema {version} (table {table} has columns "
                f"{', '.join(have)})",
                source=str(path),
                key="db",
            )


def migrate(path: Path, db: sqlite3.Connection) -> int | None:
    """Bring the file open in ``db`` (autocommit mode) to SCHEMA_VERSION, in one ``BEGIN IMMEDIATE`` transaction;
    returns the version it had, or None when it was up to date (another writer may have upgraded it meanwhile:
    the version is read again inside the transaction). Its tables are checked against its version first.
    """
    db.execute("BEGIN IMMEDIATE")
    try:
        version = int(db.execute("PRAGMA user_version").fetchone()[0])
        if version == SCHEMA_VERSION:
            db.execute("ROLLBACK")
            return None
        if version not in MIGRATIONS:
            raise version_problem(path, version)
        check_tables(path, db, version)
        for v in range(version, SCHEMA_VERSION):
            for statement in MIGRATIONS[v]:
                db.execute(statement)
        db.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
        check_tables(path, db)
    except BaseException:
        db.execute("ROLLBACK")
        raise
    db.execute("COMMIT")
    return version
