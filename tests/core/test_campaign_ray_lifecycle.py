"""The Ray backend's edges: strict settings, a dead address refused in time, a clean close, a killed driver's Ray
stopped by the next start. Each test that starts Ray starts its own (none may be running in this process).
"""

import json
import logging
import os
import re
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL
from plugin_fakes import write_distribution

from view_core.campaign import expand, parse_spec, ray_temp_dir
from view_core.campaign.runner import (
    MAX_WORKERS,
    OWNER_FILE,
    Batch,
    CampaignError,
    RayBackend,
    RetryPolicy,
    check_ray_address,
    stop_leftover_ray,
)
from view_core.errors import ConfigError

FAKES_DIR = str(Path(__file__).resolve().parent)

SPEC = """
[campaign]
name = "life"
seed = 3
trials = {trials}

[axes]
task = ["pick", "push", "move"]

[variants.view]
explorer = "fake"
explorer_params = {{ sleep_s = {sleep_s} }}
"""


def backend(**kw):
    return RayBackend(**{"trial_fn": FAKE_TRIAL, "robot_factory": FAKE_ROBOT, "poll_s": 0.1, **kw})


def unused_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def alive(pid: int) -> bool:
    """Running (a zombie waiting for its reaper is not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except OSError:
        return False


def session_members(sid: int) -> list[int]:
    """Live processes in session ``sid`` (a driver started with start_new_session: itself and all it spawned)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == sid and fields[0] not in ("Z", "X"):
                out.append(int(entry.name))
    return out


def kill_session(sid: int) -> None:
    for pid in session_members(sid):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


# settings ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "key", "message"),
    [
        ({"workers": 0}, "workers", "expected >= 1, got 0"),
        ({"workers": True}, "workers", "expected an integer, got True"),
        ({"workers": "4"}, "workers", "expected an integer, got '4'"),
        ({"workers": 2.0}, "workers", "expected an integer, got 2.0"),
        ({"workers": 100_000}, "workers", f"expected <= {MAX_WORKERS} (raise max_workers to allow more)"),
        ({"workers": 9, "max_workers": 8}, "workers", "expected <= 8"),
        ({"num_cpus": 0}, "num_cpus", "expected >= 1"),
        ({"poll_s": float("inf")}, "poll_s", "expected a finite number > 0"),
        ({"connect_timeout_s": float("nan")}, "connect_timeout_s", "expected a finite number > 0"),
        ({"startup_timeout_s": -1}, "startup_timeout_s", "expected a finite number > 0"),
        ({"grow_every_s": False}, "grow_every_s", "expected a finite number > 0"),
        ({"address": "nonsense"}, "address", "expected 'auto', 'host:port' or 'ray://host:port'"),
        ({"address": "ray://head:99999"}, "address", "expected 'auto'"),
    ],
)
def test_backend_settings_are_strict_and_bounded(kwargs, key, message):
    with pytest.raises(ConfigError, match=re.escape(f"RayBackend.{key}: {message}")) as e:
        backend(**kwargs)
    assert e.value.key == key


def test_more_workers_than_the_bound_are_allowed_when_raised_deliberately():
    assert backend(workers=2000, max_workers=4096).workers == 2000


def test_a_pool_too_thin_for_the_cluster_starts_capped_with_a_message(caplog):
    b = backend(workers=100_000, max_workers=100_000)
    with caplog.at_level(logging.WARNING, logger="view_core.campaign.runner"):
        b._size_pool(16.0)
    assert b.workers == 64 and b._cpus_per_actor == 0.25  # never 0.00016 CPU each
    assert b.notes == [
        "100000 Ray workers asked for, the cluster has 16 CPUs: starting 64 (0.25 CPU each, at most 4 per CPU); "
        "more start as nodes join"
    ]
    assert b.notes[0] in caplog.text
    shared = backend(workers=5)
    shared._size_pool(2.0)
    assert (shared.workers, shared._cpus_per_actor, shared.notes) == (5, 0.4, [])  # a modest share is kept
    default = backend()
    default._size_pool(3.0)
    assert (default.workers, default._cpus_per_actor) == (3, 1.0)


def test_a_joined_cluster_short_of_cpus_starts_one_actor_per_cpu_and_grows():
    b = backend(address="127.0.0.1:6379", workers=8)
    b._size_pool(2.0)  # the autoscaler request needs a connected Ray: here it is skipped, and the note says no more
    assert (b.workers, b._cpus_per_actor) == (2, 1.0)
    assert b.notes == [
        "8 Ray workers asked for, the cluster has 2 CPUs: starting 2 (1 CPU each); more start as nodes join"
    ]


def test_auto_is_checked_at_the_address_ray_would_join(monkeypatch):
    port = unused_port()
    monkeypatch.setenv("RAY_ADDRESS", f"127.0.0.1:{port}")
    with pytest.raises(CampaignError, match=rf"the Ray cluster at auto \(127\.0\.0\.1:{port}\) does not answer"):
        check_ray_address("auto", timeout_s=0.5)


# a cluster that does not answer -----------------------------------------------------------------------------------
def test_an_address_with_nothing_listening_fails_in_time_naming_it():
    import ray

    port = unused_port()
    b = backend(address=f"127.0.0.1:{port}", connect_timeout_s=1.5)
    trials = expand(parse_spec(SPEC.format(trials=1, sleep_s=0)))
    t0 = time.monotonic()
    with pytest.raises(CampaignError, match=rf"the Ray cluster at 127\.0\.0\.1:{port} does not answer"):
        b.run(Batch(trials, RetryPolicy(), lambda t, r: None))
    assert time.monotonic() - t0 < 10
    assert not ray.is_initialized()
    b.close()  # nothing to close, and safe
    with pytest.raises(CampaignError, match=rf"ray://127\.0\.0\.1:{port} does not answer \(.*\) within 1 s"):
        check_ray_address(f"ray://127.0.0.1:{port}", timeout_s=1.0)


def test_an_address_that_answers_but_is_not_ray_fails_in_time():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]
    conns = []
    stop = threading.Event()

    def accept():  # accept and say nothing, as a wrong service might
        server.settimeout(0.1)
        while not stop.is_set():
            try:
                conns.append(server.accept()[0])
            except OSError:
                pass

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    try:
        t0 = time.monotonic()
        with pytest.raises(CampaignError, match=rf"something listens at 127\.0\.0\.1:{port} but does not speak"):
            check_ray_address(f"127.0.0.1:{port}", timeout_s=2.0)
        assert time.monotonic() - t0 < 6
    finally:
        stop.set()
        thread.join(5)
        for c in conns:
            c.close()
        server.close()


# a clean close ----------------------------------------------------------------------------------------------------
def ray_processes_of(temp: Path) -> list[int]:
    """Independently of the backend: processes whose command line or open files name ``temp``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid() or not alive(int(entry.name)):
            continue
        try:
            names = [(entry / "cmdline").read_bytes().decode(errors="replace")]
            fds = list((entry / "fd").iterdir())
        except OSError:  # gone, or not ours
            continue
        for fd in fds:
            try:
                names.append(os.readlink(fd))
            except OSError:  # closed meanwhile
                pass
        if any(str(temp) in n for n in names):
            found.append(int(entry.name))
    return found


@pytest.mark.slow
def test_a_sigterm_handler_closing_the_backend_mid_run_leaves_no_ray_process(tmp_path, monkeypatch):
    import ray

    assert not ray.is_initialized()
    monkeypatch.setenv("PYTHONPATH", FAKES_DIR + os.pathsep + os.environ.get("PYTHONPATH", ""))
    temp = ray_temp_dir(tmp_path)
    b = backend(workers=1, temp_dir=temp)
    seen = []

    def on_sigterm(signum, frame):  # the driver's handler, installed before Ray starts
        seen.append(signum)
        b.close()

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    trials = expand(parse_spec(SPEC.format(trials=4, sleep_s=0.1).replace('"fake"', '"view"')))
    got = []

    def emit(trial, record):
        got.append(record.status)
        owner = json.loads((temp / OWNER_FILE).read_text())
        assert owner["pid"] == os.getpid()  # the instance names its driver while it runs
        if len(got) == 2:
            assert ray_processes_of(temp)  # the instance really runs under temp (else the check below is empty)
            os.kill(os.getpid(), signal.SIGTERM)

    try:
        # ray.init's own SIGTERM handler (sys.exit: SystemExit here) did not replace the driver's
        with pytest.raises(CampaignError, match=r"the Ray backend was closed with \d+ trial\(s\) unfinished"):
            b.run(Batch(trials, RetryPolicy(), emit))
        assert got == ["done", "done"] and seen == [signal.SIGTERM] and not ray.is_initialized()
        assert not (temp / OWNER_FILE).exists()
        assert ray_processes_of(temp) == []  # close() returned with nothing of its instance left running
        os.kill(os.getpid(), signal.SIGTERM)  # ray.shutdown reset SIGTERM under Python: it is the driver's again
        assert seen == [signal.SIGTERM] * 2  # and its second close() was harmless
    finally:
        signal.signal(signal.SIGTERM, previous)
        b.close()


def test_a_live_owner_is_never_stopped(tmp_path):
    temp = tmp_path / "ray"
    temp.mkdir()
    child = subprocess.Popen(
        [sys.executable, "-c", f"import time; f = open({str(temp / 'x.log')!r}, 'w'); time.sleep(60)"]
    )
    try:
        ticks = int(Path(f"/proc/{child.pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
        record = {"pid": child.pid, "host": socket.gethostname(), "start_ticks": ticks}
        (temp / OWNER_FILE).write_text(json.dumps(record))
        deadline = time.monotonic() + 10
        while not (temp / "x.log").exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        with pytest.raises(CampaignError, match=f"belongs to a running driver \\(pid {child.pid} on "):
            stop_leftover_ray(temp)
        assert child.poll() is None
        # the same pid recorded with another start time is a recycled pid: that owner is dead, its files stale
        (temp / OWNER_FILE).write_text(json.dumps({**record, "start_ticks": ticks - 1}))
        assert stop_leftover_ray(temp) == [child.pid]
        assert child.wait(10) == -signal.SIGKILL and not (temp / OWNER_FILE).exists()
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(10)


# a killed driver's Ray, stopped by the next start -----------------------------------------------------------------
def count(db: Path) -> int:
    try:
        con = sqlite3.connect(db, timeout=5)
        try:
            return int(con.execute("SELECT COUNT(*) FROM trials").fetchone()[0])
        finally:
            con.close()
    except sqlite3.OperationalError:
        return 0


@pytest.mark.slow
def test_the_next_start_stops_what_a_sigkilled_driver_left(tmp_path):
    dist = write_distribution(tmp_path / "dist")
    spec = tmp_path / "life.toml"
    spec.write_text(SPEC.format(trials=4, sleep_s=0.1))
    run = tmp_path / "run"
    db = run / "results.db"
    temp = ray_temp_dir(run)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([FAKES_DIR, str(dist), os.environ.get("PYTHONPATH", "")]),
        "OMP_NUM_THREADS": "1",
    }
    cmd = [sys.executable, "-m", "view_core.cli", "campaign", "run", str(spec), "--db", str(db), "--no-progress"]
    cmd += ["--trial-fn", FAKE_TRIAL, "--robot-factory", FAKE_ROBOT, "--backend", "ray", "--workers", "1"]
    first = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    sessions = [first.pid]
    try:
        deadline = time.monotonic() + 60
        while count(db) < 2:
            assert first.poll() is None, first.stderr.read().decode()
            assert time.monotonic() < deadline, "the driver wrote no trial in time"
            time.sleep(0.02)
        os.kill(first.pid, signal.SIGKILL)
        first.wait(10)
        time.sleep(1.0)  # what dies with the driver has died
        left = session_members(first.pid)
        assert left, "a SIGKILLed driver left no Ray process (then this test checks nothing)"
        found = ray_processes_of(temp)
        assert all(pid in found or not alive(pid) for pid in left)  # they are found by the run's Ray temp dir
        second = subprocess.run(cmd, env=env, capture_output=True, timeout=120, start_new_session=True)
        assert second.returncode == 0, second.stderr.decode()
        assert [pid for pid in left if alive(pid)] == []
        said = re.search(r"stopped (\d+) Ray process\(es\) a killed driver left under (\S+)", second.stderr.decode())
        # some of what was left may exit by itself meanwhile (the raylet, its workers); the agents do not
        assert said and int(said[1]) >= 1 and said[2] == str(temp), second.stderr.decode()
        assert ray_processes_of(temp) == []  # and the second driver left none of its own
        assert count(db) == 12
    finally:
        if first.poll() is None:
            first.kill()
            first.wait(10)
        if first.stderr:
            first.stderr.close()
        for sid in sessions:
            kill_session(sid)
        for pid in ray_processes_of(temp):
            os.kill(pid, signal.SIGKILL)
