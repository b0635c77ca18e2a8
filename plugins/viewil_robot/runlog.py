"""A real-robot run's rollout log: every executed rollout, stored as it arrives, so an interrupted run resumes.

``RolloutLog(run_dir, resume=...)`` keeps ``run_dir/rollouts.sqlite``: one row per executed rollout holding the
request (the reset's seed and scene, the plan, what was asked to be seen; msgpack, so equal requests are equal
bytes) and the result (``wire.rollout_to_wire``: arrays as raw bytes, so a replayed result is the executed one bit
for bit). Each row is committed before the rollout is handed to the learner.

Resuming relies on the learn loop being a pure function of its configuration, seed and rollout results: replaying
the logged results in order, the learner asks for the same plans again, and the first plan past the log's end is the
first that moves the arm. A resumed run that asks for another plan than the logged one (other settings, another
seed) is refused with ``RunLogError`` naming the rollout, before anything moves.
"""

from __future__ import annotations

import datetime as dt
import sqlite3
from pathlib import Path
from typing import Any

import msgpack

from viewil_robot import wire
from viewil_robot.errors import RunLogError

__all__ = ["RolloutLog", "LOG_NAME", "LOG_VERSION"]

LOG_NAME = "rollouts.sqlite"
LOG_VERSION = 1


class RolloutLog:
    """The rollouts of one run under ``run_dir`` (created). ``resume``: continue the rollouts already there (without
    it, a log that holds rollouts is refused, so a run is never continued by accident). ``robot_name``: the robot
    the run is on; a log of another robot is refused.
    """

    def __init__(self, run_dir: str | Path, *, resume: bool, robot_name: str) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOG_NAME
        if not resume and self.path.exists():
            held = _count(self.path)
            if held:
                raise RunLogError(
                    f"{self.path} already holds {held} rollouts of a run; pass --resume to continue it, or choose "
                    "another run directory"
                )
        self.run_dir.mkdir(parents=True, exist_ok=True)
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            self._db.execute(
                "CREATE TABLE IF NOT EXISTS rollouts (i INTEGER PRIMARY KEY, request BLOB NOT NULL, "
                "result BLOB NOT NULL, wall_s REAL NOT NULL, recorded_at TEXT NOT NULL)"
            )
        except sqlite3.DatabaseError as exc:
            raise RunLogError(f"{self.path} is not a rollout log: {exc}") from exc
        meta = dict(self._db.execute("SELECT key, value FROM meta").fetchall())
        if not meta:
            now = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
            with self._db:
                self._db.executemany(
                    "INSERT INTO meta VALUES (?, ?)",
                    [("version", str(LOG_VERSION)), ("robot_name", robot_name), ("created_at", now)],
                )
        elif meta.get("version") != str(LOG_VERSION):
            raise RunLogError(f"{self.path}: log version {meta.get('version')!r}, this viewil reads {LOG_VERSION}")
        elif meta.get("robot_name") != robot_name:
            raise RunLogError(
                f"{self.path} is a run on robot {meta.get('robot_name')!r}, not {robot_name!r}; resume it there"
            )
        self._count = int(self._db.execute("SELECT COUNT(*) FROM rollouts").fetchone()[0])

    def __len__(self) -> int:
        return self._count

    def entry(self, i: int) -> tuple[bytes, wire.RolloutMsg]:
        """The request bytes and the decoded result of rollout ``i`` (0-based)."""
        row = self._db.execute("SELECT request, result FROM rollouts WHERE i = ?", (i,)).fetchone()
        if row is None:
            raise RunLogError(f"{self.path}: no rollout {i}")
        request, result = bytes(row[0]), bytes(row[1])
        try:
            values = msgpack.unpackb(result, raw=False, strict_map_key=True)
            return request, wire.RolloutMsg.model_validate(values)
        except Exception as exc:  # a damaged row: say which
            raise RunLogError(f"{self.path}: rollout {i} cannot be read back: {exc}") from exc

    def append(self, request: bytes, result: dict[str, Any], *, wall_s: float) -> None:
        """Store the next rollout (``result``: ``wire.rollout_to_wire``), committed before this returns."""
        blob = msgpack.packb(result, use_bin_type=True)
        now = dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")
        with self._db:
            self._db.execute(
                "INSERT INTO rollouts VALUES (?, ?, ?, ?, ?)", (self._count, request, blob, float(wall_s), now)
            )
        self._count += 1

    def close(self) -> None:
        self._db.close()


def _count(path: Path) -> int:
    try:
        db = sqlite3.connect(path)
    except sqlite3.DatabaseError:
        return 1  # not a log we can read: never overwrite it
    try:
        return int(db.execute("SELECT COUNT(*) FROM rollouts").fetchone()[0])
    except sqlite3.DatabaseError:
        return 1
    finally:
        db.close()
