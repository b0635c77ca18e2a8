"""The Ray backend on one local Ray instance shared by the module (Ray takes seconds to start on 2 cores)."""

import json
import logging
import os
import shutil
from pathlib import Path

import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL, fake_registry

from view_core.campaign import RayBackend, ResultStore, SerialBackend, parse_spec, ray_temp_dir, run_campaign

pytestmark = pytest.mark.slow

FAKES_DIR = str(Path(__file__).resolve().parent)


@pytest.fixture(scope="module")
def ray_instance(tmp_path_factory):
    import ray

    # Ray workers import the fake trial function by module name: every Ray process inherits this environment
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = FAKES_DIR + (os.pathsep + old if old else "")
    temp = ray_temp_dir(tmp_path_factory.mktemp("ray"))
    ray.init(
        num_cpus=2, include_dashboard=False, _temp_dir=str(temp), log_to_driver=False, logging_level=logging.WARNING
    )
    yield ray
    ray.shutdown()
    shutil.rmtree(temp, ignore_errors=True)
    if old is None:
        os.environ.pop("PYTHONPATH", None)
    else:
        os.environ["PYTHONPATH"] = old


def spec_text(extra="", *, trials=3, retries=1, timeout_s=60.0):
    return f"""
[campaign]
name = "ray"
seed = 21
trials = {trials}
retries = {retries}
timeout_s = {timeout_s}

[axes]
task = ["pick", "move"]
noise_std_m = [0.05, 0.2]

[variants.view]
explorer = "view"
explorer_params = {{ sleep_s = 0.05 }}
{extra}
"""


def ray_backend(workers, **kw):
    return RayBackend(workers=workers, trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT, poll_s=0.1, **kw)


def table(db):
    """Everything a trial computed (not where or how fast it ran)."""
    with ResultStore(db) as store:
        trials = [
            (t.key, t.seed, t.status, t.success, t.rollouts, t.grasp_rollouts, t.waypoints_json) for t in store.trials()
        ]
        rollouts = [(r.key, r.idx, r.score, r.rewards_json) for r in store.rollouts()]
    return trials, rollouts


def test_serial_and_ray_give_the_same_table(ray_instance, tmp_path):
    text = spec_text('[variants.prior]\nexplorer = "prior"\n')
    serial = run_campaign(
        parse_spec(text),
        backend=SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT),
        db_path=tmp_path / "serial.db",
    )
    backend = ray_backend(3)
    ray = run_campaign(parse_spec(text), backend=backend, db_path=tmp_path / "ray.db")
    assert serial.done == ray.done == 24 and ray.failed == 0 and ray.workers == 3
    assert table(tmp_path / "serial.db") == table(tmp_path / "ray.db")
    with ResultStore(tmp_path / "ray.db") as store:
        (run,) = store.runs(1)
        assert run.backend == "ray" and run.workers == 3


def test_a_raising_trial_is_retried_on_another_actor_then_failed(ray_instance, tmp_path):
    text = spec_text('[variants.bad]\nexplorer = "view"\nexplorer_params = { behaviour = "raise" }\n', trials=1)
    summary = run_campaign(parse_spec(text), backend=ray_backend(2), db_path=tmp_path / "r.db")
    assert (summary.done, summary.failed) == (4, 4)
    with ResultStore(tmp_path / "r.db") as store:
        failed = [t for t in store.trials() if t.status == "failed"]
    for t in failed:
        assert t.attempts == 2 and t.variant == "bad"
        heads = t.error.split("\n--- last attempt ---\n")[0].split("; attempt")
        where = [h.split("(", 1)[1].split(")", 1)[0] for h in heads]
        assert len(where) == 2 and where[0] != where[1], t.error  # the retry ran on the other actor


def test_a_hanging_trial_is_timed_out_and_its_actor_replaced(ray_instance, tmp_path):
    text = spec_text(
        '[variants.hang]\nexplorer = "view"\nexplorer_params = { behaviour = "hang" }\n', trials=1, timeout_s=2.0
    )
    backend = ray_backend(2)
    summary = run_campaign(parse_spec(text), backend=backend, db_path=tmp_path / "r.db")
    assert (summary.done, summary.failed) == (4, 4)
    assert backend.replaced >= 8  # every timed-out attempt killed its actor (4 trials x 2 attempts)
    with ResultStore(tmp_path / "r.db") as store:
        for t in store.trials():
            if t.variant == "hang":
                assert t.attempts == 2 and "TrialTimeout: trial timed out after 2 s" in t.error


def test_a_dead_actor_is_replaced_and_its_trial_retried(ray_instance, tmp_path):
    text = spec_text(
        '[variants.die]\nexplorer = "view"\n'
        f'explorer_params = {{ behaviour = "die-once", marker_dir = "{tmp_path}" }}\n',
        trials=1,
    )
    backend = ray_backend(2)
    summary = run_campaign(parse_spec(text), backend=backend, db_path=tmp_path / "r.db")
    assert (summary.done, summary.failed) == (8, 0)
    assert backend.replaced >= 4
    with ResultStore(tmp_path / "r.db") as store:
        attempts = {t.variant: set() for t in store.trials()}
        for t in store.trials():
            attempts[t.variant].add(t.attempts)
    assert attempts == {"view": {1}, "die": {2}}


def test_more_actors_than_cores_share_them(ray_instance, tmp_path):
    backend = ray_backend(5)
    summary = run_campaign(parse_spec(spec_text(trials=2)), backend=backend, db_path=tmp_path / "r.db")
    assert summary.done == 8 and summary.workers == 5
    assert backend._cpus_per_actor == pytest.approx(0.4)


def test_the_trained_residual_is_shipped_to_the_workers(ray_instance, tmp_path):
    text = spec_text(
        '[variants.res]\nexplorer = "view"\nuse_residual = true\n'
        '[residual]\nplugin = "fake"\ntrain_trials = 4\ntrain_variant = "view"\n',
        trials=1,
    )
    db = tmp_path / "run" / "r.db"
    summary = run_campaign(parse_spec(text), backend=ray_backend(2), db_path=db, registry=fake_registry())
    assert summary.stages["train"].done == 4 and summary.stages["main"].done == 8
    with ResultStore(db) as store:
        (art,) = store.artifacts(1)
        res = [t for t in store.trials(stage="main") if t.variant == "res"]
    for t in res:
        assert json.loads(t.config_json)["residual_path"] == art.path
        local = t.physics_reason.split("residual ", 1)[1]
        # the worker loaded its own copy, named by content, as a worker on another node would have to
        assert local != art.path and art.sha256[:16] in local
