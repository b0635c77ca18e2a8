"""The results database: SQLite in WAL mode, one file per run folder, written only by the campaign driver.

Tables: ``campaigns`` (the spec, its digest and seed: one experiment per campaign name), ``runs`` (one row per
``campaign run`` invocation: backend, workers, machine, versions, status, the extension it made), ``trials`` (one row
per finished trial, unique per campaign and key), ``rollouts`` (one row per executed rollout of a trial, for learning
curves), ``artifacts`` (files a stage produced, e.g. trained residuals, named by their sha256 and never replaced) and
``lease`` (the driver that may write: pid, host, heartbeat).

One writer: a driver takes the lease in a transaction (``acquire_lease``); a second driver is refused with a message
naming the holder, and a stale lease (a dead pid on this host; on another host, a heartbeat older than
``lease_timeout_s``) is taken over and its run marked interrupted. Every trial write checks, in its own transaction,
that this store still holds the lease and that the campaign's stored spec digest is the one the trial was planned
from.

Crash safety: a trial and its rollouts (and the run's counters) are written in one ``BEGIN IMMEDIATE`` transaction
with ``synchronous=FULL``, so a driver killed at any moment (SIGKILL included) leaves every trial either fully written
or absent; the unique ``(campaign_id, key)`` constraint makes a second write of the same trial impossible, and a
resumed run skips what is there.

Readers (``campaign status``, ``export``, reports) use ``ResultReader``: the file opened read-only (``mode=ro``), its
schema version and tables checked, every ``sqlite3`` error turned into a one-line ConfigError naming the file; it
never creates a table or changes the journal mode.

Rows come back as frozen dataclasses (``view_core.campaign.rows``) holding the values as stored. The schema and its
versions are ``view_core.campaign.store_schema``'s: a schema-2 file is upgraded when a ``ResultStore`` opens it (two
nullable rollout columns added; its hashes untouched) and read as it is by a ``ResultReader``; a file of any other
version is refused with a ConfigError naming the file.

``grasp_agreement`` counts, per variant, the rollouts where the camera observer's grasp signal (``holding_grasp``)
and the physics judge's (``holding_physics``) agree and disagree, and the waypoints the camera did not see.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import socket
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from view_core.campaign.grid import PlannedTrial
from view_core.campaign.rows import (
    ArtifactRow,
    CampaignRow,
    ExistingTrial,
    GraspAgreementRow,
    LeaseRow,
    RolloutRow,
    RunRow,
    RunStatus,
    TrialRecord,
    TrialRow,
    from_sql,
)
from view_core.campaign.spec import CampaignSpec
from view_core.campaign.store_schema import (
    ADDED_ROLLOUT_COLUMNS,
    READABLE_VERSIONS,
    SCHEMA,
    SCHEMA_VERSION,
    check_tables,
    migrate,
    rollout_columns,
    sql_problem,
    version_problem,
)
from view_core.errors import ConfigError, ShapeError

__all__ = [
    "ResultStore",
    "ResultReader",
    "ExistingTrial",
    "TrialRecord",
    "LeaseHeld",
    "SCHEMA_VERSION",
    "LEASE_TIMEOUT_S",
]

#: a lease whose heartbeat is older than this is stale (the heartbeat is renewed every LEASE_TIMEOUT_S / 10)
LEASE_TIMEOUT_S = 120.0
#: the longest text value (a trial's error, its waypoints) a row may hold, characters
MAX_TEXT_CHARS = 10_000_000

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


class LeaseHeld(ConfigError):
    """Another driver holds the database's run lease; carries the holder (``LeaseRow``)."""

    def __init__(self, message: str, *, source: str, holder: LeaseRow) -> None:
        super().__init__(message, source=source, key="db")
        self.holder = holder


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _holder_text(holder: LeaseRow, now: float) -> str:
    run = f"run {holder.run_id} of " if holder.run_id is not None else ""
    return (
        f"{run}campaign {holder.campaign!r} by pid {holder.pid} on host {holder.host} "
        f"(heartbeat {now - holder.heartbeat_at:.0f} s ago)"
    )


class _Reads:
    """The queries readers and the writer share; ``self._db`` is the connection, ``self.path`` the file."""

    path: Path
    _db: sqlite3.Connection
    #: the rollouts table has holding_physics / occluded_rows (schema 3; a reader of a schema-2 file reads None)
    _vision_columns: bool

    def _rollout_column(self, name: str) -> str:
        """The SQL for one of the rollouts columns schema 3 added: the column, or NULL in a schema-2 file."""
        return f"r.{name}" if self._vision_columns else "NULL"

    def _rows(self, sql: str, args: Sequence[Any] = ()) -> list[sqlite3.Row]:
        try:
            return list(self._db.execute(sql, tuple(args)).fetchall())
        except sqlite3.Error as exc:
            raise sql_problem(self.path, exc) from exc

    def campaigns(self) -> list[CampaignRow]:
        return [from_sql(CampaignRow, r) for r in self._rows("SELECT * FROM campaigns ORDER BY id")]

    def campaign(self, name: str) -> CampaignRow | None:
        rows = self._rows("SELECT * FROM campaigns WHERE name = ?", (name,))
        return from_sql(CampaignRow, rows[0]) if rows else None

    def runs(self, campaign_id: int) -> list[RunRow]:
        return [
            from_sql(RunRow, r)
            for r in self._rows("SELECT * FROM runs WHERE campaign_id = ? ORDER BY id", (campaign_id,))
        ]

    def lease(self) -> LeaseRow | None:
        """Who holds the run lease (None: no driver is writing)."""
        rows = self._rows("SELECT * FROM lease")
        return from_sql(LeaseRow, rows[0]) if rows else None

    def existing(self, campaign_id: int) -> dict[str, ExistingTrial]:
        """Key -> what is stored, for resuming."""
        rows = self._rows("SELECT key, status, config_hash, seed FROM trials WHERE campaign_id = ?", (campaign_id,))
        return {r["key"]: ExistingTrial(r["status"], r["config_hash"], int(r["seed"])) for r in rows}

    def trials(self, campaign_id: int | None = None, *, stage: str | None = None) -> list[TrialRow]:
        """Trial rows (every column), in key order."""
        where, args = _filters("", campaign_id, stage)
        sql = f"SELECT * FROM trials WHERE 1 = 1{where} ORDER BY campaign_id, key"
        return [from_sql(TrialRow, r) for r in self._rows(sql, args)]

    def rollouts(self, campaign_id: int | None = None, *, stage: str | None = None) -> list[RolloutRow]:
        """Rollout rows joined with their trial's identity (campaign, key, stage, variant, task, cell, seed)."""
        vision = ", ".join(f"{self._rollout_column(c)} AS {c}" for c in ADDED_ROLLOUT_COLUMNS)
        sql = (
            "SELECT c.name AS campaign, t.key, t.stage, t.variant, t.task, t.noise_std_m, t.cell_json, t.seed,"
            " r.idx, r.subtask, r.phase, r.score, r.rewards_json, r.positions_json, r.holding_grasp, r.physics_success,"
            f" r.object_lost, r.sim_steps, r.wall_s, {vision} FROM rollouts r JOIN trials t ON t.id = r.trial_id"
            " JOIN campaigns c ON c.id = t.campaign_id WHERE 1 = 1"
        )
        where, args = _filters("t.", campaign_id, stage)
        sql += where + " ORDER BY t.campaign_id, t.key, r.idx"
        return [from_sql(RolloutRow, r) for r in self._rows(sql, args)]

    def grasp_agreement(
        self, campaign_id: int | None = None, *, stage: str | None = None, by_task: bool = False
    ) -> list[GraspAgreementRow]:
        """How often the camera observer's grasp signal and the physics judge agree, per campaign, stage and variant
        (and task, with ``by_task``), in that order. Every variant with rollouts has a row; one whose rollouts carry
        no vision signal (the state observer, or rollouts of a schema-2 file) counts 0 ``with_vision``.
        """
        physics, occluded = self._rollout_column("holding_physics"), self._rollout_column("occluded_rows")
        task = "t.task" if by_task else "NULL"
        sql = (
            f"SELECT c.name AS campaign, t.stage, t.variant, {task} AS task, COUNT(*) AS rollouts,"
            f" TOTAL({physics} IS NOT NULL) AS with_vision,"
            f" TOTAL({physics} IS NOT NULL AND r.holding_grasp = {physics}) AS agree,"
            f" TOTAL(r.holding_grasp = 1 AND {physics} = 0) AS vision_only,"
            f" TOTAL(r.holding_grasp = 0 AND {physics} = 1) AS physics_only,"
            f" TOTAL({occluded}) AS occluded_rows, TOTAL(COALESCE({occluded}, 0) > 0) AS occluded_rollouts"
            " FROM rollouts r JOIN trials t ON t.id = r.trial_id JOIN campaigns c ON c.id = t.campaign_id WHERE 1 = 1"
        )
        where, args = _filters("t.", campaign_id, stage)
        group = "c.id, t.stage, t.variant" + (", t.task" if by_task else "")
        sql += f"{where} GROUP BY {group} ORDER BY {group}"
        counts = ("rollouts", "with_vision", "agree", "vision_only", "physics_only", "occluded_rows")
        return [
            GraspAgreementRow(
                campaign=r["campaign"],
                stage=r["stage"],
                variant=r["variant"],
                task=r["task"],
                **{k: int(r[k]) for k in (*counts, "occluded_rollouts")},
            )
            for r in self._rows(sql, args)
        ]

    def counts(self, campaign_id: int) -> dict[str, dict[str, int]]:
        """Stage -> {"done": n, "failed": n}."""
        out: dict[str, dict[str, int]] = {}
        for r in self._rows(
            "SELECT stage, status, COUNT(*) AS n FROM trials WHERE campaign_id = ? GROUP BY stage, status",
            (campaign_id,),
        ):
            out.setdefault(r["stage"], {"done": 0, "failed": 0})[r["status"]] = int(r["n"])
        return out

    def artifact(self, campaign_id: int, name: str) -> ArtifactRow | None:
        """The newest artifact called ``name`` (older ones are kept)."""
        rows = self._rows(
            "SELECT * FROM artifacts WHERE campaign_id = ? AND name = ? ORDER BY created_at DESC, rowid DESC LIMIT 1",
            (campaign_id, name),
        )
        return from_sql(ArtifactRow, rows[0]) if rows else None

    def artifacts(self, campaign_id: int) -> list[ArtifactRow]:
        return [
            from_sql(ArtifactRow, r)
            for r in self._rows(
                "SELECT * FROM artifacts WHERE campaign_id = ? ORDER BY name, created_at, rowid", (campaign_id,)
            )
        ]

    def integrity_check(self) -> str:
        """SQLite's own check: "ok" for an intact file."""
        return "; ".join(r[0] for r in self._rows("PRAGMA integrity_check"))

    def close(self) -> None:
        self._db.close()


class ResultReader(_Reads):
    """A results database opened read-only (``mode=ro``) for status, export and reports; a context manager.

    Refuses, with a one-line ConfigError naming the file, a missing file, a directory, a file that is not SQLite, an
    empty or unrelated SQLite database and one of a schema version it cannot read; a schema-2 file is read as it is
    (its rollouts' holding_physics and occluded_rows are None). Writes nothing, ever.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise ConfigError(f"--db {self.path}: no such results database", source=str(self.path), key="db")
        if not self.path.is_file():
            raise ConfigError(f"--db {self.path}: not a file", source=str(self.path), key="db")
        try:
            self._db = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True, timeout=30.0)
        except sqlite3.Error as exc:
            raise sql_problem(self.path, exc) from exc
        self._db.row_factory = sqlite3.Row
        with _closed_on_error(self._db, self.path):
            version = int(self._db.execute("PRAGMA user_version").fetchone()[0])
            if version == 0:
                raise ConfigError(
                    f"{self.path}: not a viewil results database (no schema version; empty or another program's)",
                    source=str(self.path),
                    key="db",
                )
            if version not in READABLE_VERSIONS:
                raise version_problem(self.path, version)
            check_tables(self.path, self._db, version)
            self._vision_columns = set(ADDED_ROLLOUT_COLUMNS) <= set(rollout_columns(self._db))

    def __enter__(self) -> ResultReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ResultStore(_Reads):
    """One SQLite results database, for writing. Use as a context manager, or call ``close``.

    Creates the tables in a new (or empty) file and upgrades a schema-2 file (``store_schema.migrate``; the version
    it had is kept in ``upgraded_from``); refuses a file that holds other tables, one of a schema version it cannot
    read and anything that is not SQLite, with a ConfigError naming the file and touching nothing.
    """

    def __init__(self, path: str | Path, *, lease_timeout_s: float = LEASE_TIMEOUT_S) -> None:
        self.path = Path(path)
        self.lease_timeout_s = float(lease_timeout_s)
        if self.path.exists() and not self.path.is_file():
            raise ConfigError(f"--db {self.path}: not a file", source=str(self.path), key="db")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._token: str | None = None
        self._heartbeat: threading.Thread | None = None
        self._stop = threading.Event()
        #: the schema version this file had when this store upgraded it on opening (None: it was up to date)
        self.upgraded_from: int | None = None
        try:
            self._db = sqlite3.connect(self.path, timeout=60.0, isolation_level=None)
        except sqlite3.Error as exc:
            raise sql_problem(self.path, exc) from exc
        self._db.row_factory = sqlite3.Row
        with _closed_on_error(self._db, self.path):
            self._open()

    def _open(self) -> None:
        version = int(self._db.execute("PRAGMA user_version").fetchone()[0])
        if version == 0:
            others = sorted(r[0] for r in self._db.execute("SELECT name FROM sqlite_master"))
            if others:
                raise ConfigError(
                    f"{self.path}: holds tables that are not a viewil results database ({', '.join(others[:5])}); "
                    "use another --db",
                    source=str(self.path),
                    key="db",
                )
        elif version not in READABLE_VERSIONS:
            raise version_problem(self.path, version)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute("PRAGMA foreign_keys=ON")
        if version == 0:
            with self._tx() as db:
                for statement in SCHEMA.split(";"):
                    if statement.strip():
                        db.execute(statement)
                db.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
        elif version != SCHEMA_VERSION:
            self.upgraded_from = migrate(self.path, self._db)
        check_tables(self.path, self._db)
        self._vision_columns = True

    def close(self) -> None:
        self.release_lease()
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

    # the run lease -----------------------------------------------------------------------------------------------
    def acquire_lease(self, campaign: str) -> str | None:
        """Take the database's run lease for this process; returns a note when a stale lease was taken over.

        LeaseHeld (a ConfigError naming the holder) when a live driver holds it. Stale: a holder on this host whose
        pid is dead, or one on another host whose heartbeat is older than ``lease_timeout_s``; its run (and any run
        still marked running) is then marked interrupted. The heartbeat is renewed by a background thread until
        ``release_lease``.
        """
        if self._token is not None:
            return None
        now, host, pid = time.time(), socket.gethostname(), os.getpid()
        note = None
        with self._tx() as db:
            row = db.execute("SELECT * FROM lease").fetchone()
            if row is not None:
                holder = from_sql(LeaseRow, row)
                # on this host the pid says it all (a long C call may delay heartbeats); elsewhere, the heartbeat
                here = holder.host == host
                dead = here and holder.pid != pid and not _pid_alive(holder.pid)
                silent = not here and now - holder.heartbeat_at > self.lease_timeout_s
                if not (dead or silent):
                    raise LeaseHeld(
                        f"{self.path}: in use by {_holder_text(holder, now)}; wait for it to finish or stop it "
                        f"(a lease is taken over once its pid is dead on its host, or its heartbeat is older than "
                        f"{self.lease_timeout_s:g} s)",
                        source=str(self.path),
                        holder=holder,
                    )
                why = "is no longer running" if dead else f"sent no heartbeat for {now - holder.heartbeat_at:.0f} s"
                note = f"{self.path}: took over the stale lease of {_holder_text(holder, now)}: the driver {why}"
                db.execute("DELETE FROM lease")
            stopped = "the driver stopped without finishing (killed?); its lease was recovered"
            db.execute("UPDATE runs SET status = 'interrupted', reason = ? WHERE status = 'running'", (stopped,))
            token = uuid.uuid4().hex
            db.execute(
                "INSERT INTO lease (id, token, campaign, run_id, pid, host, acquired_at, heartbeat_at)"
                " VALUES (1, ?, ?, NULL, ?, ?, ?, ?)",
                (token, campaign, pid, host, now, now),
            )
        self._token = token
        self._stop.clear()
        self._heartbeat = threading.Thread(target=self._beat, name="viewil-lease-heartbeat", daemon=True)
        self._heartbeat.start()
        return note

    def _beat(self) -> None:
        every = max(0.05, self.lease_timeout_s / 10)
        con = sqlite3.connect(self.path, timeout=60.0, isolation_level=None)
        try:
            while not self._stop.wait(every):
                try:
                    con.execute("UPDATE lease SET heartbeat_at = ? WHERE token = ?", (time.time(), self._token))
                except sqlite3.Error:
                    continue  # busy for longer than the timeout: try again at the next beat
        finally:
            con.close()

    def release_lease(self) -> None:
        """Give the lease back (safe to call twice, and when none is held)."""
        self._stop.set()
        if self._heartbeat is not None:
            self._heartbeat.join()
            self._heartbeat = None
        if self._token is not None:
            token, self._token = self._token, None
            with self._tx() as db:
                db.execute("DELETE FROM lease WHERE token = ?", (token,))

    def _check_lease(self, db: sqlite3.Connection) -> None:
        if self._token is None:
            return
        row = db.execute("SELECT * FROM lease").fetchone()
        if row is None or row["token"] != self._token:
            holder = "nobody" if row is None else _holder_text(from_sql(LeaseRow, row), time.time())
            raise LeaseHeld(
                f"{self.path}: this driver lost its run lease (now held by {holder}); nothing more is written",
                source=str(self.path),
                holder=from_sql(LeaseRow, row) if row is not None else _no_holder(),
            )
        db.execute("UPDATE lease SET heartbeat_at = ? WHERE token = ?", (time.time(), self._token))

    # campaigns and runs ------------------------------------------------------------------------------------------
    def ensure_campaign(self, spec: CampaignSpec, *, expected: dict[str, int], replace: bool = False) -> int:
        """The campaign's id, creating its row; ``replace``: store ``spec`` as the campaign's spec (an extension).

        The driver decides whether a spec may replace the stored one (``view_core.campaign.driver``).
        """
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
            self._check_lease(db)
            row = db.execute("SELECT id FROM campaigns WHERE name = ?", (spec.name,)).fetchone()
            if row is None:
                cur = db.execute(
                    "INSERT INTO campaigns (name, source, spec_toml, spec_json, spec_digest, seed, trials_per_cell,"
                    " expected_json, created_at, updated_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (spec.name, *values, now, now),
                )
                return int(cur.lastrowid or 0)
            if replace:
                db.execute(
                    "UPDATE campaigns SET source = ?, spec_toml = ?, spec_json = ?, spec_digest = ?, seed = ?,"
                    " trials_per_cell = ?, expected_json = ?, updated_at = ? WHERE id = ?",
                    (*values, now, row["id"]),
                )
            return int(row["id"])

    def begin_run(
        self,
        campaign_id: int,
        *,
        backend: str,
        workers: int | None,
        address: str | None,
        meta: dict[str, Any],
        spec_digest: str = "",
        extension: dict[str, Any] | None = None,
    ) -> int:
        with self._tx() as db:
            self._check_lease(db)
            cur = db.execute(
                "INSERT INTO runs (campaign_id, backend, workers, address, started_at, meta_json, spec_digest,"
                " extension_json) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    campaign_id,
                    backend,
                    workers,
                    address,
                    time.time(),
                    json.dumps(meta, sort_keys=True),
                    spec_digest,
                    None if extension is None else json.dumps(extension, sort_keys=True),
                ),
            )
            run_id = int(cur.lastrowid or 0)
            if self._token is not None:
                db.execute("UPDATE lease SET run_id = ? WHERE token = ?", (run_id, self._token))
            return run_id

    def end_run(
        self,
        run_id: int,
        *,
        status: RunStatus = "finished",
        reason: str | None = None,
        wall_s: float,
        workers: int | None = None,
    ) -> None:
        """Close the run's row: its status and why; the trial counters were kept as trials were written."""
        with self._tx() as db:
            db.execute(
                "UPDATE runs SET finished_at = ?, status = ?, reason = ?, wall_s = ?, workers = COALESCE(?, workers)"
                " WHERE id = ?",
                (time.time(), status, reason, wall_s, workers, run_id),
            )

    # trials ------------------------------------------------------------------------------------------------------
    def write_trial(
        self,
        campaign_id: int,
        run_id: int | None,
        trial: PlannedTrial,
        record: TrialRecord,
        *,
        label: str,
        replace_failed: bool = False,
        spec_digest: str | None = None,
    ) -> bool:
        """Write one finished trial, its rollouts and the run's counters atomically. False when the key is already
        stored (done, or failed without ``replace_failed``): nothing is written twice.

        spec_digest: the stored spec the trial was planned from; checked inside the transaction (as is the lease,
        when this store holds one), so a trial of a changed experiment is never written. A result that cannot be
        stored (a NaN score, a value too large for SQLite) raises ShapeError and writes nothing.
        """
        cols = _trial_columns(campaign_id, run_id, trial, record, label)
        rollouts = _rollout_values(trial, record)
        names = ", ".join(cols)
        marks = ", ".join("?" for _ in cols)
        try:
            with self._tx() as db:
                self._check_lease(db)
                if spec_digest is not None:
                    row = db.execute("SELECT spec_digest FROM campaigns WHERE id = ?", (campaign_id,)).fetchone()
                    if row is None or row["spec_digest"] != spec_digest:
                        raise ConfigError(
                            f"{self.path}: trial {trial.key} was planned from spec {spec_digest}, but the stored "
                            f"spec is now {row['spec_digest'] if row else 'gone'}; nothing written",
                            source=str(self.path),
                            key=trial.key,
                        )
                if replace_failed:
                    db.execute(
                        "DELETE FROM trials WHERE campaign_id = ? AND key = ? AND status = 'failed'",
                        (campaign_id, trial.key),
                    )
                cur = db.execute(f"INSERT INTO trials ({names}) VALUES ({marks})", tuple(cols.values()))
                trial_id = cur.lastrowid
                db.executemany(
                    "INSERT INTO rollouts (trial_id, idx, subtask, phase, score, rewards_json, positions_json,"
                    " holding_grasp, physics_success, object_lost, sim_steps, wall_s, holding_physics, occluded_rows)"
                    " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    [(trial_id, *r) for r in rollouts],
                )
                if run_id is not None:
                    counter = "trials_done" if record.status == "done" else "trials_failed"
                    db.execute(f"UPDATE runs SET {counter} = {counter} + 1 WHERE id = ?", (run_id,))
        except sqlite3.IntegrityError as exc:
            if "UNIQUE" in str(exc) and "trials" in str(exc):
                return False
            raise ShapeError(f"trial {trial.key}: its result cannot be stored: {exc}") from exc
        except (OverflowError, sqlite3.DataError, sqlite3.InterfaceError) as exc:
            raise ShapeError(f"trial {trial.key}: its result cannot be stored: {exc}") from exc
        return True

    # artifacts ---------------------------------------------------------------------------------------------------
    def put_artifact(self, campaign_id: int, name: str, path: str, sha256: str, meta: dict[str, Any]) -> None:
        """Record a file a stage produced, by its sha256. One already recorded keeps its path and metadata (it is
        never replaced) and becomes the newest of its name again.
        """
        with self._tx() as db:
            self._check_lease(db)
            db.execute(
                "INSERT INTO artifacts (campaign_id, name, path, sha256, meta_json, created_at)"
                " VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT (campaign_id, sha256) DO UPDATE SET created_at ="
                " excluded.created_at",
                (campaign_id, name, path, sha256, json.dumps(meta, sort_keys=True), time.time()),
            )


def _no_holder() -> LeaseRow:
    return LeaseRow(id=1, token="", campaign="", run_id=None, pid=0, host="", acquired_at=0.0, heartbeat_at=0.0)


def _text(key: str, name: str, value: str | None) -> str | None:
    if value is not None and len(value) > MAX_TEXT_CHARS:
        raise ShapeError(
            f"trial {key}: its result cannot be stored: {name} has {len(value)} characters (most {MAX_TEXT_CHARS})"
        )
    return value


def _trial_columns(
    campaign_id: int, run_id: int | None, trial: PlannedTrial, record: TrialRecord, label: str
) -> dict[str, Any]:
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
        "error": _text(trial.key, "error", record.error),
        "finished_at": time.time(),
    }
    for name in _RESULT_COLUMNS:
        value = getattr(res, name) if res is not None else None
        cols[name] = int(value) if isinstance(value, bool) else value
    cols["physics_reason"] = _text(trial.key, "physics_reason", cols["physics_reason"])
    if cols["wall_s"] is None:
        cols["wall_s"] = record.wall_s
    if res is not None:
        cols["waypoints_json"] = _text(
            trial.key,
            "waypoints",
            json.dumps({k: getattr(res, k) for k in ("prior_waypoints_m", "solution_waypoints_m", "true_waypoints_m")}),
        )
    return cols


def _rollout_values(trial: PlannedTrial, record: TrialRecord) -> list[tuple[Any, ...]]:
    """The rollouts' column values (without the trial id); ShapeError for a value SQLite cannot hold as stated."""
    out = []
    for r in record.result.log if record.result is not None else []:
        try:
            score = float(r.score)
            row = (
                int(r.index),
                int(r.subtask),
                str(r.phase),
                score,
                json.dumps([float(x) for x in r.rewards]),
                _text(trial.key, "positions", json.dumps(r.positions_m)),
                int(bool(r.holding_grasp)),
                int(bool(r.physics_success)),
                int(bool(r.object_lost)),
                int(r.sim_steps),
                float(r.wall_s),
                None if r.holding_physics is None else int(bool(r.holding_physics)),
                int(r.occluded_rows),
            )
        except (TypeError, ValueError, OverflowError) as exc:
            raise ShapeError(f"trial {trial.key}: rollout {r.index}: its result cannot be stored: {exc}") from exc
        if math.isnan(score):
            raise ShapeError(f"trial {trial.key}: rollout {r.index}: its result cannot be stored: the score is NaN")
        out.append(row)
    return out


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


@contextlib.contextmanager
def _closed_on_error(db: sqlite3.Connection, path: Path) -> Iterator[None]:
    """Close ``db`` if the block raises; an sqlite3 error becomes the one-line ConfigError naming ``path``."""
    try:
        yield
    except sqlite3.Error as exc:
        db.close()
        raise sql_problem(path, exc) from exc
    except BaseException:
        db.close()
        raise
