"""Crash-safety soak: SIGKILLs of campaign drivers (serial and Ray) and of Ray workers, then the stored results are
compared with an uninterrupted run.

    .venv/bin/python benchmarks/kill_soak.py drivers --serial 20 --ray 3 --out /tmp/soak-drivers
    .venv/bin/python benchmarks/kill_soak.py workers --kills 5 --out /tmp/soak-workers

Uses the tests' fake trial function and fake plugins (tests/core), so a trial costs milliseconds and the soak is
about the engine. Prints one summary line; exits non-zero if a trial is missing, duplicated or different.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "core"))
import test_campaign_kill as k

from view_core.campaign import SerialBackend, parse_spec, ray_temp_dir, run_campaign


def _setup(root: Path, trials: int, sleep_s: float) -> tuple[Path, str]:
    shutil.rmtree(root, ignore_errors=True)
    root.mkdir(parents=True)
    k._DIST[:] = [str(k.write_distribution(root / "dist"))]
    text = k.SPEC.replace("sleep_s = 0.04", f"sleep_s = {sleep_s}").replace("trials = 16", f"trials = {trials}")
    (root / "kill.toml").write_text(text)
    return root / "kill.toml", text


def _clean(text: str, root: Path) -> list[tuple]:
    backend = SerialBackend(trial_fn=k.FAKE_TRIAL, robot_factory=k.FAKE_ROBOT)
    run_campaign(parse_spec(text), backend=backend, db_path=root / "clean.db")
    return k.check_database(root / "clean.db")


def drivers(n_serial: int, n_ray: int, root: Path) -> bool:
    spec_path, text = _setup(root, trials=100, sleep_s=0.02)
    total, db, rng, kills, t0 = 300, root / "results.db", random.Random(11), 0, time.monotonic()
    for i in range(n_serial + n_ray):
        backend = ["--backend", "serial"] if i < n_serial else ["--backend", "ray", "--workers", "2"]
        before = k.count(db)
        if before >= total:
            break
        cmd = k.driver(spec_path, db, *backend)
        proc = subprocess.Popen(
            cmd, env=k.env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
        )
        end = time.monotonic() + 120
        while k.count(db) <= before and proc.poll() is None and time.monotonic() < end:
            time.sleep(0.005)
        time.sleep(rng.uniform(0.0, 0.3))
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            kills += 1
        proc.wait(20)
        k._reap_session(proc.pid)
        k.check_database(db)
    done = subprocess.run(k.driver(spec_path, db, "--backend", "serial"), env=k.env(), capture_output=True, timeout=600)
    rows = k.check_database(db)
    same = done.returncode == 0 and rows == _clean(text, root)
    left = subprocess.run(["pgrep", "-f", str(ray_temp_dir(root))], capture_output=True, text=True).stdout.split()
    print(
        f"driver kills landed: {kills} ({n_serial} serial, {n_ray} Ray); trials stored {len(rows)} of {total}, each"
        f" once; identical to an uninterrupted run: {same}; Ray processes of the run folder left: {len(left)};"
        f" {time.monotonic() - t0:.0f} s"
    )
    return same and len(rows) == total and not left


def workers(n_kills: int, root: Path) -> bool:
    spec_path, text = _setup(root, trials=30, sleep_s=0.05)
    db, rng, killed, t0 = root / "results.db", random.Random(3), 0, time.monotonic()
    cmd = k.driver(spec_path, db, "--backend", "ray", "--workers", "2")
    proc = subprocess.Popen(cmd, env=k.env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    while killed < n_kills and proc.poll() is None and time.monotonic() - t0 < 400:
        pids = subprocess.run(["pgrep", "-f", "ray::RayTrialWorker"], capture_output=True, text=True).stdout.split()
        if pids and k.count(db) >= 5 + 8 * killed:
            os.kill(int(rng.choice(pids)), signal.SIGKILL)
            killed += 1
        time.sleep(0.2)
    proc.communicate(timeout=600)
    k._reap_session(proc.pid)
    rows = k.check_database(db)
    con = sqlite3.connect(db)
    attempts = con.execute("SELECT SUM(attempts) FROM trials").fetchone()[0]
    con.close()
    same = proc.returncode == 0 and rows == _clean(text, root)
    print(
        f"worker kills: {killed}; driver exit {proc.returncode}; trials stored {len(rows)} of 90, each once, in"
        f" {attempts} attempts; identical to an uninterrupted run: {same}; {time.monotonic() - t0:.0f} s"
    )
    return same and len(rows) == 90


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=["drivers", "workers"])
    ap.add_argument("--serial", type=int, default=20)
    ap.add_argument("--ray", type=int, default=3)
    ap.add_argument("--kills", type=int, default=5)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ok = drivers(a.serial, a.ray, a.out) if a.what == "drivers" else workers(a.kills, a.out)
    raise SystemExit(0 if ok else 1)


if __name__ == "__main__":
    main()
