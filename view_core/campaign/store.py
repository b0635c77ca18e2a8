"""The results database: SQLite in WAL mode, one file per run folder, written only by the campaign driver.

Tables: ``campaigns`` (the spec, its digest and seed), ``runs`` (one row per ``campaign run`` invocation: backend,
workers, machine, versions), ``trials`` (one row per finished trial, unique per campaign and key), ``rollouts`` (one
row per executed rollout of a trial, for learning curves) and ``artifacts`` (files a stage produced, e.g. the trained
residual).

Crash safety: a trial and its rollouts are written in one ``BEGIN IMMEDIATE`` transaction with ``synchronous=FULL``,
so a driver killed at any moment (SIGKILL included) leaves every trial either fully written or absent; the unique
``(campaign_id, key)`` constraint makes a second write of the same trial impossible, and a resumed run skips what is
there. Readers (``campaign status``, reports) may open the file while a driver writes.

Rows come back as frozen dataclasses (``view_core.campaign.rows``: ``CampaignRow``, ``RunRow``, ``TrialRow``,
``RolloutRow``, ``ArtifactRow``) holding the values as stored; a database of another schema version is refused with a
ConfigError naming the file.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from view_core.campaign.grid import PlannedTrial
from view_core.campaign.rows import (
    ArtifactRow,
    CampaignRow,
    ExistingTrial,
    RolloutRow,
    RunRow,
    TrialRecord,
    TrialRow,
    from_sql,
)
from view_core.campaign.spec import CampaignSpec
from view_core.errors import ConfigError

__all__ = ["ResultStore", "ExistingTrial", "TrialRecord", "SCHEMA_VERSION"]

SCHEMA_VERSION = 1

_SCHEMA = """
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
    meta_json TEXT NOT NULL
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
    PRIMARY KEY (trial_id, idx)
);
CREATE TABLE IF NOT EXISTS artifacts (
    campaign_id INTEGER NOT NULL REFERENCES campaigns(id),
    name TEXT NOT NULL,
    path TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    meta_json TEXT NOT NULL,
    created_at REAL NOT NULL,
    PRIMARY KEY (campaign_id, name)
);
"""

#: trial result fields copied into columns of the same name
_RESULT_COLUMNS = (
    "success",
    "rollouts",
    "grasp_rollouts",
    "task_rollouts",
    "waypoints",
    "explorer_done",
    "physics_success",
    "physics_reason",
    "object_lost_rollouts",
    "wall_s",
)


class ResultStore:
    """One SQLite results database. Use as a context manager, or call ``close``."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path, timeout=60.0, isolation_level=None)
        self._db.row_factory = sqlite3.Row
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute("PRAGMA foreign_keys=ON")
        version = self._db.execute("PRAGMA user_version").fetchone()[0]
        if version not in (0, SCHEMA_VERSION):
            self._db.close()
            raise ConfigError(
                f"{self.path}: results database schema version {version}; this viewil reads version "
                f"{SCHEMA_VERSION}: use the viewil that wrote it, or another --db",
                source=str(self.path),
                key="db",
            )
        self._db.executescript(_SCHEMA)
        self._db.execute(f"PRAGMA user_version={SCHEMA_VERSION}")

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        self._db.execute("BEGIN IMMEDIATE")
        try:
            yield self._db
        except BaseException:
            self._db.execute("ROLLBACK")
            raise
        else:
            self._db.execute("COMMIT")

    # campaigns and runs ------------------------------------------------------------------------------------------
    def ensure_campaign(self, spec: CampaignSpec, *, expected: dict[str, int]) -> int:
        """The campaign's id, creating its row or updating the stored spec (trials are checked separately)."""
        now = time.time()
        values = (
            spec.source,
            spec.text,
            json.dumps(spec.to_json()),  # key order kept: it is the order axes and variants are reported in
            spec.digest(),
            spec.campaign.seed,
            spec.campaign.trials,
            json.dumps(expected, sort_keys=True),
        )
        with self._tx() as db:
            row = db.execute("SELECT id FROM campaigns WHERE name = ?", (spec.name,)).fetchone()
            if row is None:
                cur = db.execute(
                    "INSERT INTO campaigns (name, source, spec_toml, spec_json, spec_digest, seed, trials_per_cell,"
                    " expected_json, created_at, updated_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (spec.name, *values, now, now),
                )
                return int(cur.lastrowid or 0)
            db.execute(
                "UPDATE campaigns SET source = ?, spec_toml = ?, spec_json = ?, spec_digest = ?, seed = ?,"
                " trials_per_cell = ?, expected_json = ?, updated_at = ? WHERE id = ?",
                (*values, now, row["id"]),
            )
            return int(row["id"])

    def begin_run(
        self, campaign_id: int, *, backend: str, workers: int | None, address: str | None, meta: dict[str, Any]
    ) -> int:
        with self._tx() as db:
            cur = db.execute(
                "INSERT INTO runs (campaign_id, backend, workers, address, started_at, meta_json)"
                " VALUES (?, ?, ?, ?, ?, ?)",
                (campaign_id, backend, workers, address, time.time(), json.dumps(meta, sort_keys=True)),
            )
            return int(cur.lastrowid or 0)

    def end_run(self, run_id: int, *, done: int, failed: int, wall_s: float, workers: int | None = None) -> None:
        with self._tx() as db:
            db.execute(
                "UPDATE runs SET finished_at = ?, trials_done = ?, trials_failed = ?, wall_s = ?,"
                " workers = COALESCE(?, workers) WHERE id = ?",
                (time.time(), done, failed, wall_s, workers, run_id),
            )

    def campaigns(self) -> list[CampaignRow]:
        return [from_sql(CampaignRow, r) for r in self._db.execute("SELECT * FROM campaigns ORDER BY id")]

    def campaign(self, name: str) -> CampaignRow | None:
        row = self._db.execute("SELECT * FROM campaigns WHERE name = ?", (name,)).fetchone()
        return None if row is None else from_sql(CampaignRow, row)

    def runs(self, campaign_id: int) -> list[RunRow]:
        return [
            from_sql(RunRow, r)
            for r in self._db.execute("SELECT * FROM runs WHERE campaign_id = ? ORDER BY id", (campaign_id,))
        ]

    # trials ------------------------------------------------------------------------------------------------------
    def existing(self, campaign_id: int) -> dict[str, ExistingTrial]:
        """Key -> what is stored, for resuming."""
        rows = self._db.execute(
            "SELECT key, status, config_hash, seed FROM trials WHERE campaign_id = ?", (campaign_id,)
        )
        return {r["key"]: ExistingTrial(r["status"], r["config_hash"], int(r["seed"])) for r in rows}

    def write_trial(
        self,
        campaign_id: int,
        run_id: int | None,
        trial: PlannedTrial,
        record: TrialRecord,
        *,
        label: str,
        replace_failed: bool = False,
    ) -> bool:
        """Write one finished trial and its rollouts atomically. False when the key is already stored (done, or
        failed without ``replace_failed``): nothing is written twice.
        """
        res = record.result
        config = trial.config
        cols: dict[str, Any] = {
            "campaign_id": campaign_id,
            "run_id": run_id,
            "key": trial.key,
            "stage": trial.stage,
            "variant": trial.variant,
            "label": label,
            "task": config.task,
            "noise_model": config.noise_model,
            "noise_std_m": config.noise_std_m,
            "compressor": config.compressor,
            "explorer": config.explorer,
            "residual": config.residual,
            "cell_json": json.dumps(trial.cell_dict, sort_keys=True),
            "trial_index": trial.index,
            "seed": trial.seed,
            "config_hash": config.digest(),
            "config_json": json.dumps(config.model_dump(mode="json"), sort_keys=True),
            "status": record.status,
            "attempts": record.attempts,
            "node": record.node,
            "worker_pid": record.worker_pid,
            "error": record.error,
            "finished_at": time.time(),
        }
        for name in _RESULT_COLUMNS:
            value = getattr(res, name) if res is not None else None
            cols[name] = int(value) if isinstance(value, bool) else value
        if cols["wall_s"] is None:
            cols["wall_s"] = record.wall_s
        if res is not None:
            cols["waypoints_json"] = json.dumps(
                {k: getattr(res, k) for k in ("prior_waypoints_m", "solution_waypoints_m", "true_waypoints_m")}
            )
        names = ", ".join(cols)
        marks = ", ".join("?" for _ in cols)
        try:
            with self._tx() as db:
                if replace_failed:
                    db.execute(
                        "DELETE FROM trials WHERE campaign_id = ? AND key = ? AND status = 'failed'",
                        (campaign_id, trial.key),
                    )
                cur = db.execute(f"INSERT INTO trials ({names}) VALUES ({marks})", tuple(cols.values()))
                trial_id = cur.lastrowid
                db.executemany(
                    "INSERT INTO rollouts (trial_id, idx, subtask, phase, score, rewards_json, positions_json,"
                    " holding_grasp, physics_success, object_lost, sim_steps, wall_s)"
                    " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    [
                        (
                            trial_id,
                            int(r.index),
                            int(r.subtask),
                            str(r.phase),
                            float(r.score),
                            json.dumps([float(x) for x in r.rewards]),
                            json.dumps(r.positions_m),
                            int(bool(r.holding_grasp)),
                            int(bool(r.physics_success)),
                            int(bool(r.object_lost)),
                            int(r.sim_steps),
                            float(r.wall_s),
                        )
                        for r in (res.log if res is not None else [])
                    ],
                )
        except sqlite3.IntegrityError as exc:
            if "UNIQUE" in str(exc) and "trials" in str(exc):
                return False
            raise
        return True

    def trials(self, campaign_id: int | None = None, *, stage: str | None = None) -> list[TrialRow]:
        """Trial rows (every column), in key order."""
        where, args = _filters("", campaign_id, stage)
        sql = f"SELECT * FROM trials WHERE 1 = 1{where} ORDER BY campaign_id, key"
        return [from_sql(TrialRow, r) for r in self._db.execute(sql, args)]

    def rollouts(self, campaign_id: int | None = None, *, stage: str | None = None) -> list[RolloutRow]:
        """Rollout rows joined with their trial's identity (campaign, key, stage, variant, task, cell, seed)."""
        sql = (
            "SELECT c.name AS campaign, t.key, t.stage, t.variant, t.task, t.noise_std_m, t.cell_json, t.seed,"
            " r.idx, r.subtask, r.phase, r.score, r.rewards_json, r.positions_json, r.holding_grasp, r.physics_success,"
            " r.object_lost, r.sim_steps, r.wall_s FROM rollouts r JOIN trials t ON t.id = r.trial_id"
            " JOIN campaigns c ON c.id = t.campaign_id WHERE 1 = 1"
        )
        where, args = _filters("t.", campaign_id, stage)
        sql += where + " ORDER BY t.campaign_id, t.key, r.idx"
        return [from_sql(RolloutRow, r) for r in self._db.execute(sql, args)]

    def counts(self, campaign_id: int) -> dict[str, dict[str, int]]:
        """Stage -> {"done": n, "failed": n}."""
        out: dict[str, dict[str, int]] = {}
        for r in self._db.execute(
            "SELECT stage, status, COUNT(*) AS n FROM trials WHERE campaign_id = ? GROUP BY stage, status",
            (campaign_id,),
        ):
            out.setdefault(r["stage"], {"done": 0, "failed": 0})[r["status"]] = int(r["n"])
        return out

    # artifacts ---------------------------------------------------------------------------------------------------
    def put_artifact(self, campaign_id: int, name: str, path: str, sha256: str, meta: dict[str, Any]) -> None:
        with self._tx() as db:
            db.execute(
                "INSERT OR REPLACE INTO artifacts (campaign_id, name, path, sha256, meta_json, created_at)"
                " VALUES (?, ?, ?, ?, ?, ?)",
                (campaign_id, name, path, sha256, json.dumps(meta, sort_keys=True), time.time()),
            )

    def artifact(self, campaign_id: int, name: str) -> ArtifactRow | None:
        row = self._db.execute(
            "SELECT * FROM artifacts WHERE campaign_id = ? AND name = ?", (campaign_id, name)
        ).fetchone()
        return None if row is None else from_sql(ArtifactRow, row)

    def artifacts(self, campaign_id: int) -> list[ArtifactRow]:
        return [
            from_sql(ArtifactRow, r)
            for r in self._db.execute("SELECT * FROM artifacts WHERE campaign_id = ? ORDER BY name", (campaign_id,))
        ]

    # health ------------------------------------------------------------------------------------------------------
    def integrity_check(self) -> str:
        """SQLite's own check: "ok" for an intact file."""
        return "; ".join(r[0] for r in self._db.execute("PRAGMA integrity_check"))


def _filters(prefix: str, campaign_id: int | None, stage: str | None) -> tuple[str, list[Any]]:
    """The ``AND ...`` clauses and their arguments selecting one campaign and/or stage of the trials table."""
    sql, args = "", list[Any]()
    if campaign_id is not None:
        sql += f" AND {prefix}campaign_id = ?"
        args.append(campaign_id)
    if stage is not None:
        sql += f" AND {prefix}stage = ?"
        args.append(stage)
    return sql, args
