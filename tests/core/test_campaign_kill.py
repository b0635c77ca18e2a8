"""A driver really killed with SIGKILL mid-campaign, then resumed: every trial exactly once, the database intact."""

import os
import random
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL
from plugin_fakes import write_distribution

from view_core.campaign import SerialBackend, parse_spec, ray_temp_dir, run_campaign

FAKES_DIR = str(Path(__file__).resolve().parent)
TRIALS = 3 * 16

SPEC = """
[campaign]
name = "kill"
seed = 4
trials = 16

[axes]
task = ["pick", "push", "move"]

[variants.view]
explorer = "fake"
explorer_params = { sleep_s = 0.04 }
"""
#: the fake explorer (its parameters are the fake trial's behaviour) as an installed distribution, for the drivers
_DIST: list[str] = []


@pytest.fixture(autouse=True, scope="module")
def fake_plugins(tmp_path_factory):
    _DIST[:] = [str(write_distribution(tmp_path_factory.mktemp("dist")))]


def driver(spec: Path, db: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "view_core.cli",
        "campaign",
        "run",
        str(spec),
        "--db",
        str(db),
        "--no-progress",
        "--trial-fn",
        FAKE_TRIAL,
        "--robot-factory",
        FAKE_ROBOT,
        *extra,
    ]


def env() -> dict[str, str]:
    old = os.environ.get("PYTHONPATH")
    path = os.pathsep.join([FAKES_DIR, *_DIST, *([old] if old else [])])
    return {**os.environ, "PYTHONPATH": path, "OMP_NUM_THREADS": "1"}


def count(db: Path) -> int:
    try:
        con = sqlite3.connect(db, timeout=5)
        try:
            return int(con.execute("SELECT COUNT(*) FROM trials").fetchone()[0])
        finally:
            con.close()
    except sqlite3.DatabaseError:  # not created yet (or its first page not written yet)
        return 0


def kill_after(cmd: list[str], db: Path, at_least: int, deadline_s: float = 50.0) -> int:
    proc = subprocess.Popen(cmd, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        end = time.monotonic() + deadline_s
        while count(db) < at_least:
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else "driver exited"
            assert time.monotonic() < end, "the driver did not write trials in time"
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        if proc.stderr:
            proc.stderr.close()
        _reap_session(proc.pid)
    assert proc.returncode == -signal.SIGKILL
    return count(db)


def _reap_session(sid: int) -> None:
    """SIGKILL whatever the killed driver left behind in its own session (Ray's per-node agents outlive it)."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[3]) == sid:  # field 6 of /proc/<pid>/stat: session id
            try:
                os.kill(int(entry.name), signal.SIGKILL)
            except ProcessLookupError:
                pass


def assert_whole_trials(db: Path) -> None:
    """Every committed trial has exactly its rollouts, and no rollout lacks its trial (read in one snapshot)."""
    con = sqlite3.connect(db, timeout=5)
    try:
        con.execute("BEGIN")
        bad = con.execute(
            "SELECT COUNT(*) FROM trials t"
            " WHERE t.rollouts != (SELECT COUNT(*) FROM rollouts r WHERE r.trial_id = t.id)"
        ).fetchone()[0]
        orphans = con.execute(
            "SELECT COUNT(*) FROM rollouts r LEFT JOIN trials t ON t.id = r.trial_id WHERE t.id IS NULL"
        ).fetchone()[0]
        assert (bad, orphans) == (0, 0)
    finally:
        con.close()


def check_database(db: Path) -> list[tuple]:
    con = sqlite3.connect(db)
    try:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        rows = con.execute("SELECT key, seed, status, success, rollouts FROM trials ORDER BY key").fetchall()
        assert len(rows) == len({r[0] for r in rows})  # exactly once
        # no partial trial: every trial has exactly its rollouts, and no rollout lacks its trial
        bad = con.execute(
            "SELECT COUNT(*) FROM trials t"
            " WHERE t.rollouts != (SELECT COUNT(*) FROM rollouts r WHERE r.trial_id = t.id)"
        ).fetchone()[0]
        orphans = con.execute(
            "SELECT COUNT(*) FROM rollouts r LEFT JOIN trials t ON t.id = r.trial_id WHERE t.id IS NULL"
        ).fetchone()[0]
        assert bad == 0 and orphans == 0
        return rows
    finally:
        con.close()


def resume_and_compare(spec_path: Path, db: Path, tmp_path: Path) -> None:
    done = subprocess.run(driver(spec_path, db, "--backend", "serial"), env=env(), capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr.decode()
    rows = check_database(db)
    assert len(rows) == TRIALS and {r[2] for r in rows} == {"done"}
    # and the result is the one an uninterrupted run gives
    run_campaign(
        parse_spec(SPEC),
        backend=SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT),
        db_path=tmp_path / "clean.db",
    )
    assert rows == check_database(tmp_path / "clean.db")
    con = sqlite3.connect(db)
    runs = con.execute("SELECT finished_at, status, reason, trials_done FROM runs ORDER BY id").fetchall()
    lease = con.execute("SELECT COUNT(*) FROM lease").fetchone()[0]
    con.close()
    # the killed run is visible as interrupted (found so by the next driver, which took over its lease)
    assert runs[0][0] is None and runs[0][1] == "interrupted" and "lease was recovered" in runs[0][2]
    assert runs[-1][0] is not None and runs[-1][1] == "finished" and lease == 0
    assert sum(r[3] for r in runs) == TRIALS  # the counters were kept as trials were written, the killed run's too


def test_sigkill_of_a_serial_driver_then_resume(tmp_path):
    spec_path = tmp_path / "kill.toml"
    spec_path.write_text(SPEC)
    db = tmp_path / "results.db"
    written = kill_after(driver(spec_path, db, "--backend", "serial"), db, at_least=8)
    assert 8 <= written < TRIALS
    assert len(check_database(db)) == written
    resume_and_compare(spec_path, db, tmp_path)


def test_sigkill_at_random_moments_never_splits_a_trial_from_its_rollouts(tmp_path):
    """A few kills at random moments of a serial run (trials of many rollouts, written back to back): while it runs
    and after each kill, every trial row has exactly its rollouts. Were a trial and its rollouts written in two
    transactions, a reader between them (or a kill there) would find a trial short of its rollouts."""
    spec_path = tmp_path / "kill.toml"
    # trials back to back (no sleep), many of them, so that the kills land among writes and never after the last
    spec_path.write_text(SPEC.replace("sleep_s = 0.04", "sleep_s = 0.0").replace("trials = 16", "trials = 60"))
    db = tmp_path / "results.db"
    rng = random.Random(7)
    codes = []
    for _ in range(4):
        before = count(db)
        proc = subprocess.Popen(
            driver(spec_path, db, "--backend", "serial"), env=env(), stdout=subprocess.DEVNULL, start_new_session=True
        )
        try:
            end = time.monotonic() + 50
            while count(db) <= before and proc.poll() is None:
                assert time.monotonic() < end, "the driver did not write trials in time"
                time.sleep(0.005)
            kill_at = time.monotonic() + rng.uniform(0.0, 0.05)
            while time.monotonic() < kill_at:  # meanwhile, what a reader sees is never a trial without its rollouts
                assert_whole_trials(db)
            os.kill(proc.pid, signal.SIGKILL)
            codes.append(proc.wait(10))
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)
        check_database(db)
    assert codes == [-signal.SIGKILL] * 4 and count(db) < 3 * 60  # every kill landed mid-run


def test_sigterm_stops_the_driver_and_marks_the_run_interrupted(tmp_path):
    spec_path = tmp_path / "kill.toml"
    spec_path.write_text(SPEC)
    db = tmp_path / "results.db"
    proc = subprocess.Popen(
        driver(spec_path, db, "--backend", "serial"), env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        end = time.monotonic() + 50
        while count(db) < 4:
            assert proc.poll() is None and time.monotonic() < end
            time.sleep(0.02)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    assert proc.returncode == 143, err.decode()
    assert "stopped by SIGTERM" in err.decode() and "Traceback" not in err.decode()
    written = len(check_database(db))
    con = sqlite3.connect(db)
    (run,) = con.execute("SELECT status, reason, trials_done, finished_at FROM runs").fetchall()
    assert con.execute("SELECT COUNT(*) FROM lease").fetchone()[0] == 0
    con.close()
    assert run[:3] == ("interrupted", "stopped by SIGTERM", written) and run[3] is not None


@pytest.mark.slow
def test_sigkill_of_a_ray_driver_then_resume(tmp_path):
    spec_path = tmp_path / "kill.toml"
    spec_path.write_text(SPEC)
    db = tmp_path / "results.db"
    try:
        written = kill_after(driver(spec_path, db, "--backend", "ray", "--workers", "2"), db, at_least=6, deadline_s=90)
        assert 6 <= written < TRIALS
        assert len(check_database(db)) == written
        resume_and_compare(spec_path, db, tmp_path)
    finally:
        shutil.rmtree(ray_temp_dir(tmp_path), ignore_errors=True)  # where the CLI put the driver's Ray session
