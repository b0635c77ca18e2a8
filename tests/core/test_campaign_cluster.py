"""A campaign across a two-node local Ray cluster, one node killed mid-way: every trial still exactly once."""

import os
import shutil
from pathlib import Path

import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL

from view_core.campaign import RayBackend, ResultStore, parse_spec, ray_temp_dir, run_campaign

pytestmark = pytest.mark.slow

FAKES_DIR = str(Path(__file__).resolve().parent)

SPEC = """
[campaign]
name = "cluster"
seed = 8
trials = 8
retries = 2
timeout_s = 60

[axes]
task = ["pick", "push", "move"]

[variants.view]
explorer = "view"
explorer_params = { sleep_s = 0.4 }
"""


@pytest.fixture
def cluster(tmp_path, monkeypatch):
    import ray
    from ray.cluster_utils import Cluster

    assert not ray.is_initialized()
    old = os.environ.get("PYTHONPATH")
    monkeypatch.setenv("PYTHONPATH", FAKES_DIR + (os.pathsep + old if old else ""))
    # every node's session (and Ray's cluster address file) under this test's folder, not /tmp/ray
    temp = ray_temp_dir(tmp_path)
    temp.mkdir(parents=True, exist_ok=True)
    monkeypatch.setenv("RAY_TMPDIR", str(temp))
    # fast failure detection, so the test does not wait Ray's default ~30 s to declare the node dead
    system = {"health_check_period_ms": 500, "health_check_failure_threshold": 3, "health_check_initial_delay_ms": 0}
    c = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 2, "_system_config": system},
    )
    try:
        yield c
    finally:
        if ray.is_initialized():
            ray.shutdown()
        c.shutdown()
        shutil.rmtree(temp, ignore_errors=True)


def test_a_node_killed_mid_campaign_loses_no_trial(cluster, tmp_path):
    doomed = cluster.add_node(num_cpus=2)
    cluster.wait_for_nodes()
    backend = RayBackend(workers=4, address=cluster.address, trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT, poll_s=0.1)
    killed = []

    def kill_midway(state):
        if state.done >= 6 and not killed:
            killed.append(state.done)
            cluster.remove_node(doomed, allow_graceful=False)

    db = tmp_path / "results.db"
    summary = run_campaign(parse_spec(SPEC), backend=backend, db_path=db, observer=kill_midway)
    assert killed, "the node was never killed"
    assert (summary.done, summary.failed) == (24, 0)
    assert backend.replaced >= 2  # both actors of the dead node
    with ResultStore(db) as store:
        rows = store.trials()
        assert store.integrity_check() == "ok"
    assert len(rows) == len({r.key for r in rows}) == 24
    assert len({r.node for r in rows}) == 2  # trials ran on both nodes
    assert any(r.attempts > 1 for r in rows)  # the trials in flight on the dead node ran again elsewhere
