"""A real-robot run's rollout log: every executed rollout, stored as it arrives, so an interrupted run resumes.

``RolloutLog(run_dir, resume=...)`` keeps ``run_dir/rollouts.sqlite``: one row per executed rollout holding the
request (the reset's seed and scene, the plan, what was asked to be seen; msgpack, so equal requests are equal
bytes) and the result (``wire.rollout_to_wire``: arrays as raw bytes, so a replayed result is the executed one bit
for bit). Each row is committed before the rollout is handed to the learner.

One learner per run directory: ``RolloutLog`` holds an OS lock (``flock``) on ``run_dir/run.lock`` for its life,
and writes its holder (pid, host, start time, command) into the file. A second learner on the same directory, while
the first one runs, gets ``RunLockedError`` naming the lock file and the holder. The OS drops the lock when its
process dies however it dies (SIGKILL, a power cut), so a lock file whose holder is gone is free: its stale holder
record is taken over with a warning when it was written on this host; one written on another host (a run directory
on a shared file system, where locks may not reach across hosts) is refused, with what to do. A clean close clears
the record.

Resuming relies on the learn loop being a pure function of its configuration, seed and rollout results: replaying
the logged results in order, the learner asks for the same plans again, and the first plan past the log's end is the
first that moves the arm. A resumed run that asks for another plan than the logged one (other settings, another
seed) is refused with ``RunLogError`` naming the rollout, before anything moves.
"""

from __future__ import annotations

import datetime as dt
import fcntl
import json
import logging
import os
import socket
import sqlite3
import sys
from pathlib import Path
from typing import Any

import msgpack

from viewil_robot import wire
from viewil_robot.errors import RunLockedError, RunLogError

__all__ = ["RolloutLog", "RunLock", "LOG_NAME", "LOCK_NAME", "LOG_VERSION"]

log = logging.getLogger("viewil_robot.runlog")
LOG_NAME = "rollouts.sqlite"
LOCK_NAME = "run.lock"
LOG_VERSION = 1


class RunLock:
    """The exclusive lock on ``run_dir/run.lock`` (module docstring); ``release()`` is safe twice.

    RunLockedError when another learner holds it, or when the stale record in it was written on another host.
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.path = Path(run_dir) / LOCK_NAME
        self.holder: dict[str, Any] = {"pid": os.getpid(), "host": socket.gethostname()}
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise RunLogError(f"{self.path}: cannot open the run directory's lock: {exc.strerror or exc}") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise RunLockedError(
                f"{self.path}: another learner is using this run directory ({_describe(holder)}); one learner per "
                "run directory: wait for it to finish (or stop it), or choose another --run-dir",
                lock_path=str(self.path),
                holder=holder,
            ) from None
        except OSError as exc:
            os.close(fd)
            raise RunLogError(f"{self.path}: cannot lock it: {exc.strerror or exc}") from exc
        stale = _holder(fd)
        if stale and stale.get("host") != self.holder["host"]:
            os.close(fd)
            raise RunLockedError(
                f"{self.path}: held by a learner on host {stale.get('host')!r} ({_describe(stale)}), which this host "
                "cannot check; if no learner runs there any more, delete the lock file and start again",
                lock_path=str(self.path),
                holder=stale,
            )
        if stale:
            log.warning("%s: taking over the stale lock of a learner that is gone (%s)", self.path, _describe(stale))
        self.holder.update(
            since=dt.datetime.now(dt.UTC).isoformat(timespec="seconds"), command=" ".join(sys.argv)[:500]
        )
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(self.holder) + "\n").encode(), 0)
        os.fsync(fd)
        self._fd: int | None = fd

    def release(self) -> None:
        """Clear the holder record and drop the lock."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            os.ftruncate(fd, 0)
        finally:
            os.close(fd)  # closing the descriptor drops the flock


def _holder(fd: int) -> dict[str, Any]:
    """The holder record in the lock file (empty: none; a half-written one: what could be read)."""
    try:
        raw = os.pread(fd, 4096, 0)
    except OSError:
        return {}
    if not raw.strip():
        return {}
    try:
        data = json.loads(raw)
    except ValueError:
        return {"record": raw[:200].decode("utf-8", "replace")}
    return data if isinstance(data, dict) else {"record": str(data)[:200]}


def _describe(holder: dict[str, Any]) -> str:
    if not holder:
        return "holder not recorded yet"
    parts = [f"pid {holder.get('pid')}", f"host {holder.get('host')}"]
    if holder.get("since"):
        parts.append(f"since {holder['since']}")
    if holder.get("command"):
        parts.append(f"command {holder['command']!r}")
    if "record" in holder:
        parts = [f"record {holder['record']!r}"]
    return ", ".join(parts)


class RolloutLog:
    """The rollouts of one run under ``run_dir`` (created). ``resume``: continue the rollouts already there (without
    it, a log that holds rollouts is refused, so a run is never continued by accident). ``robot_name``: the robot
    the run is on; a log of another robot is refused.
    """

    def __init__(self, run_dir: str | Path, *, resume: bool, robot_name: str) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOG_NAME
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunLogError(f"{self.run_dir}: cannot create the run directory: {exc.strerror or exc}") from exc
        self.lock = RunLock(self.run_dir)
        try:
            self._open(resume=resume, robot_name=robot_name)
        except BaseException:
            self.close()
            raise

    def _open(self, *, resume: bool, robot_name: str) -> None:
        if not resume and self.path.exists():
            held = _count(self.path)
            if held:
                raise RunLogError(
                    f"{self.path} already holds {held} rollouts of a run; pass --resume to continue it, or choose "
                    "another run directory"
                )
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
        """Close the log and drop the run directory's lock; safe twice."""
        try:
            db = getattr(self, "_db", None)
            if db is not None:
                db.close()
        finally:
            self.lock.release()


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
