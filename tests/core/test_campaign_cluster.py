"""A campaign across a real two-node Ray cluster on loopback: ``ray start --head``, then a second node joining with
``ray start --address`` mid-campaign (separate processes, as on two machines). The actor pool grows onto the new node;
then every process of that node (its raylet and its workers) is SIGKILLed, as when the machine is lost: every trial
is still stored exactly once, with the results of a serial run.

Never ``ray stop`` here: it stops every Ray on the machine, other tests' included. Each node runs under its own
``--temp-dir`` inside this test's folder, and the teardown kills exactly the processes of those temp dirs.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL

from view_core.campaign import RayBackend, ResultStore, SerialBackend, parse_spec, ray_temp_dir, run_campaign

pytestmark = pytest.mark.slow

FAKES_DIR = str(Path(__file__).resolve().parent)
RAY = str(Path(sys.executable).parent / "ray")

SPEC = """
[campaign]
name = "cluster"
seed = 8
trials = 6
retries = 2
timeout_s = 60

[axes]
task = ["pick", "push", "move"]

[variants.view]
explorer = "view"
explorer_params = { sleep_s = 0.4 }
"""
#: fast failure detection, so the test does not wait Ray's default ~30 s to declare the killed node dead
SYSTEM = {"health_check_period_ms": 500, "health_check_failure_threshold": 3, "health_check_initial_delay_ms": 0}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except OSError:
        return False


def processes_of(temp: Path, needle: str | None = None) -> list[int]:
    """Live processes whose command line or open files name ``temp`` (and whose command line has ``needle``)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid() or not alive(int(entry.name)):
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            names = [cmd, *(os.readlink(fd) for fd in (entry / "fd").iterdir())]
        except OSError:
            continue
        if any(str(temp) in n for n in names) and (needle is None or needle in cmd):
            found.append(int(entry.name))
    return found


class LoopbackCluster:
    """Ray nodes started with the ``ray`` CLI as separate processes, each under ``temp/<name>``."""

    def __init__(self, temp: Path, env: dict[str, str]) -> None:
        self.temp, self.env = temp, env
        self.port = free_port()
        self.address = f"127.0.0.1:{self.port}"

    def _ray_start(self, name: str, *args: str) -> None:
        cmd = [RAY, "start", *args, "--num-cpus=1", f"--temp-dir={self.temp / name}", "--disable-usage-stats"]
        out = subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=90)
        assert out.returncode == 0, out.stdout + out.stderr

    def start_head(self) -> None:
        self._ray_start(
            "head",
            "--head",
            f"--port={self.port}",
            "--include-dashboard=false",
            f"--system-config={json.dumps(SYSTEM)}",
        )

    def add_node(self, name: str) -> int:
        """Start a node joining the head; returns its raylet's port (it names the raylet's process)."""
        port = free_port()
        self._ray_start(name, f"--address={self.address}", f"--node-manager-port={port}")
        return port

    def raylet_pid(self, name: str, port: int) -> int:
        (pid,) = processes_of(self.temp / name, needle=f"--node_manager_port={port} ")
        return pid

    def kill_node(self, name: str) -> list[int]:
        """SIGKILL every process of node ``name`` at once (a machine lost: its raylet and its workers); their pids."""
        pids = processes_of(self.temp / name)
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        return pids

    def kill_all(self) -> None:
        for _ in range(3):
            pids = processes_of(self.temp)
            if not pids:
                return
            for pid in pids:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            time.sleep(0.5)


@pytest.fixture
def cluster(tmp_path, monkeypatch):
    import ray

    assert not ray.is_initialized()
    old = os.environ.get("PYTHONPATH")
    # the raylets' workers import the fake trial function by module name; they inherit the nodes' environment
    env = {**os.environ, "PYTHONPATH": FAKES_DIR + (os.pathsep + old if old else ""), "OMP_NUM_THREADS": "1"}
    # Ray 2.61 starts clusters with token authentication: the nodes and the driver share this machine's default
    # token (~/.ray/auth_token, which a local ray.init() also creates and reads)
    subprocess.run([RAY, "get-auth-token", "--generate"], env=env, capture_output=True, check=True, timeout=60)
    temp = ray_temp_dir(tmp_path)  # short enough for Ray's unix socket paths
    c = LoopbackCluster(temp, env)
    try:
        c.start_head()
        yield c
    finally:
        if ray.is_initialized():
            ray.shutdown()
        c.kill_all()
        assert processes_of(temp) == []


def computed(db: Path) -> tuple[list[tuple], list[tuple]]:
    """Everything a trial computed (not where, how often or how fast it ran)."""
    with ResultStore(db) as store:
        trials = [(t.key, t.seed, t.status, t.success, t.rollouts, t.waypoints_json) for t in store.trials()]
        rollouts = [(r.key, r.idx, r.score, r.rewards_json) for r in store.rollouts()]
    return sorted(trials), sorted(rollouts)


def test_the_pool_grows_onto_a_joining_node_that_is_then_killed(cluster, tmp_path):
    import ray

    # two workers on a cluster of one CPU (the head): one actor, the autoscaler (none here) asked for more, and a
    # second actor once a node brings the CPU
    backend = RayBackend(
        workers=2, address=cluster.address, trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT, poll_s=0.1, grow_every_s=0.5
    )
    events: dict[str, object] = {}

    def observe(state):
        if state.done >= 2 and "joined" not in events:
            events["joined"] = state.done
            port = cluster.add_node("node")
            (node,) = [n for n in ray.nodes() if n["Alive"] and n["NodeManagerPort"] == port]
            events.update(node=node["NodeID"], raylet=cluster.raylet_pid("node", port))
        record = state.last_record
        node = events.get("node")
        if record is not None and node is not None and record.node == node and "killed" not in events:
            # a trial came back from the new node, whose actor is now running the next one: kill the node. Its
            # raylet alone would not do: the worker's result goes straight to the driver, so on a loaded machine
            # the trial in flight could still finish before the worker noticed its raylet gone
            events["killed"] = state.done
            events["pids"] = cluster.kill_node("node")

    db = tmp_path / "cluster.db"
    t0 = time.monotonic()
    summary = run_campaign(parse_spec(SPEC), backend=backend, db_path=db, observer=observe)
    assert "killed" in events, f"no trial ran on the joining node ({events})"
    assert events["raylet"] in events["pids"] and not alive(events["raylet"])
    assert (summary.done, summary.failed) == (18, 0)
    assert backend.grown == 1 and summary.workers == 2  # the pool grew with the cluster
    assert backend.notes == [
        "2 Ray workers asked for, the cluster has 1 CPUs: starting 1 (1 CPU each); more start as nodes join "
        "(the autoscaler was asked for 2 CPUs)"
    ]
    with ResultStore(db) as store:
        rows = store.trials()
        assert store.integrity_check() == "ok"
    assert len(rows) == len({r.key for r in rows}) == 18  # every trial exactly once
    assert {r.node for r in rows} >= {events["node"]}
    assert any(r.attempts > 1 for r in rows)  # the trial in flight on the killed node ran again on the head
    assert time.monotonic() - t0 < 45
    serial = SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT)
    run_campaign(parse_spec(SPEC.replace("sleep_s = 0.4", "sleep_s = 0")), backend=serial, db_path=tmp_path / "s.db")
    assert computed(db) == computed(tmp_path / "s.db")
