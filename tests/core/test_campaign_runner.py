"""The serial backend and the worker: retries, timeouts, robot reuse. (The Ray backend: test_campaign_ray.py.)"""

from dataclasses import replace
from pathlib import Path

import campaign_fakes
import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL
from fake_world import FakeWorld

from view_core.campaign import ResultStore, RetryPolicy, SerialBackend, TrialWorker, expand, parse_spec, run_campaign
from view_core.campaign.runner import Batch, RayBackend, ray_temp_dir
from view_core.campaign.worker import DEFAULT_TRIAL_FN, TrialAttempt, resolve
from view_core.config import LearnConfig
from view_core.errors import ConfigError, ShapeError
from view_core.learn import TrialResult, run_trial


def spec_text(behaviour="ok", *, trials=2, retries=2, timeout_s=30.0, marker_dir="/nonexistent"):
    return f"""
[campaign]
name = "runner"
seed = 3
trials = {trials}
retries = {retries}
timeout_s = {timeout_s}

[axes]
task = ["pick", "push"]

[variants.good]
explorer = "view"

[variants.bad]
explorer = "view"
explorer_params = {{ behaviour = "{behaviour}", marker_dir = "{marker_dir}" }}
"""


def rows(db):
    with ResultStore(db) as store:
        return {t.key: t for t in store.trials()}


def test_a_trial_that_raises_is_retried_then_recorded_failed(tmp_path):
    spec = parse_spec(spec_text("raise", retries=2))
    summary = run_campaign(
        spec, backend=SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT), db_path=tmp_path / "r.db"
    )
    assert (summary.done, summary.failed) == (4, 4)
    table = rows(tmp_path / "r.db")
    failed = [t for t in table.values() if t.status == "failed"]
    assert {t.variant for t in failed} == {"bad"}
    for t in failed:
        assert t.attempts == 3 and t.success is None and t.rollouts is None
        assert t.error.startswith("attempt 1 (")
        assert t.error.count("RuntimeError: fake trial") >= 3
        assert "Traceback" in t.error
    assert all(t.status == "done" and t.attempts == 1 for t in table.values() if t.variant == "good")


def test_a_flaky_trial_succeeds_on_its_retry(tmp_path):
    spec = parse_spec(spec_text("flaky", marker_dir=str(tmp_path)))
    summary = run_campaign(
        spec, backend=SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT), db_path=tmp_path / "r.db"
    )
    assert (summary.done, summary.failed) == (8, 0)
    attempts = {t.variant: t.attempts for t in rows(tmp_path / "r.db").values()}
    assert attempts == {"good": 1, "bad": 2}


def test_a_hanging_trial_times_out_in_the_serial_backend(tmp_path):
    spec = parse_spec(spec_text("hang", trials=1, retries=1, timeout_s=0.3))
    summary = run_campaign(
        spec, backend=SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT), db_path=tmp_path / "r.db"
    )
    assert (summary.done, summary.failed) == (2, 2)
    for t in rows(tmp_path / "r.db").values():
        if t.variant == "bad":
            assert t.attempts == 2 and "TrialTimeout: trial timed out after 0.3 s" in t.error


def test_the_worker_reuses_one_robot_and_rebuilds_it_after_a_failure(tmp_path):
    worker = TrialWorker(FAKE_TRIAL, FAKE_ROBOT)
    spec = parse_spec(spec_text("raise", trials=2))
    trials = expand(spec)
    outs = [worker.run(t.key, t.config.model_dump(mode="json"), t.seed) for t in trials if t.variant == "good"]
    assert all(o.ok for o in outs)
    assert worker.robots_created == 1
    assert len({o.result.physics_reason for o in outs}) == 1  # one robot served every trial
    bad = next(t for t in trials if t.variant == "bad")
    out = worker.run(bad.key, bad.config.model_dump(mode="json"), bad.seed)
    assert not out.ok and out.result is None and "RuntimeError" in out.error
    good = next(t for t in trials if t.variant == "good")
    assert worker.run(good.key, good.config.model_dump(mode="json"), good.seed).ok
    assert worker.robots_created == 2
    worker.close()


def test_a_different_robot_configuration_gets_its_own_robot():
    worker = TrialWorker(FAKE_TRIAL, FAKE_ROBOT)
    spec = parse_spec(spec_text(trials=1))
    t = expand(spec)[0]
    before = campaign_fakes.FakeRobot.created
    worker.run(t.key, t.config.model_dump(mode="json"), t.seed)
    other = t.config.model_copy(update={"robot_params": {"gui": False}})
    worker.run(t.key, other.model_dump(mode="json"), t.seed)
    assert worker.robots_created == 2 and campaign_fakes.FakeRobot.created == before + 2


def test_serial_backend_emits_every_trial_once_in_order():
    spec = parse_spec(spec_text(trials=3))
    trials = expand(spec)
    seen = []
    running = []
    SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=None).run(
        Batch(trials, RetryPolicy(timeout_s=5, retries=0), lambda t, r: seen.append((t.key, r.status)), running.append)
    )
    assert [k for k, _ in seen] == [t.key for t in trials]
    assert {s for _, s in seen} == {"done"}
    assert set(running) == {0, 1}


def test_trial_function_references_are_checked_up_front():
    assert resolve(FAKE_TRIAL) is campaign_fakes.fake_trial
    with pytest.raises(ConfigError, match="expected 'module:function'"):
        SerialBackend(trial_fn="campaign_fakes.fake_trial")
    with pytest.raises(ConfigError, match="cannot import 'no_such_module_xyz'"):
        SerialBackend(trial_fn="no_such_module_xyz:f")
    with pytest.raises(ConfigError, match="has no attribute 'nope'"):
        SerialBackend(trial_fn="campaign_fakes:nope")


def test_a_result_without_the_trial_fields_is_an_error():
    worker = TrialWorker("campaign_fakes:not_a_trial", None)
    t = expand(parse_spec(spec_text(trials=1)))[0]
    out = worker.run(t.key, t.config.model_dump(mode="json"), t.seed)
    assert not out.ok and "expected a TrialResult or a dict" in out.error
    out = TrialWorker("campaign_fakes:partial_trial", None).run(t.key, t.config.model_dump(mode="json"), t.seed)
    assert not out.ok and "ShapeError: trial result lacks task, seed, grasp_rollouts" in out.error


def test_a_result_given_as_a_dict_becomes_a_trial_result():
    t = expand(parse_spec(spec_text(trials=1)))[0]
    out = TrialWorker("campaign_fakes:dict_trial", None).run(t.key, t.config.model_dump(mode="json"), t.seed)
    assert out.ok and out.error is None and out.key == t.key and out.wall_s >= 0
    assert isinstance(out.result, TrialResult) and replace(out.result, wall_s=0) == replace(
        campaign_fakes.fake_trial(t.config, t.seed), wall_s=0
    )
    with pytest.raises(ShapeError, match="a result or an error"):
        TrialAttempt(key="k", node="n", pid=1, wall_s=0.0)


def test_the_worker_owns_a_demo_cache_so_each_demonstration_is_recorded_once():
    worker = TrialWorker(DEFAULT_TRIAL_FN, "campaign_fakes:counting_world")
    cfgs = [LearnConfig(task="pick", noise_std_m=s) for s in (0.05, 0.1, 0.15)]
    outs = [worker.run(f"k{i}", c.model_dump(mode="json"), 3) for i, c in enumerate(cfgs)]
    assert all(o.ok for o in outs), [o.error for o in outs]
    assert worker.robots_created == 1 and worker.demos.hits == 2 and len(worker.demos) == 1
    assert worker._robot.demos == 1  # three variants of one (task, seed) on one robot: one recording
    for cfg, out in zip(cfgs, outs, strict=True):
        fresh = run_trial(cfg, 3, robot=FakeWorld())  # no cache, a new world: the same result
        assert out.result.to_dict() | {"wall_s": 0, "log": None} == fresh.to_dict() | {"wall_s": 0, "log": None}
        assert [r.rewards for r in out.result.log] == [r.rewards for r in fresh.log]
    worker.close()


def test_a_ray_backend_needs_at_least_one_worker():
    with pytest.raises(ConfigError, match="RayBackend.workers: expected >= 1, got 0") as info:
        RayBackend(workers=0, trial_fn=FAKE_TRIAL)
    assert info.value.key == "workers"


def test_ray_temp_dir_stays_under_the_unix_socket_limit(tmp_path):
    assert ray_temp_dir(Path("/tmp/r")) == Path("/tmp/r/ray")
    deep = tmp_path / ("x" * 80) / "run"
    short = ray_temp_dir(deep)
    assert short != deep / "ray" and len(str(short)) + 72 <= 107
    assert ray_temp_dir(deep) == short  # stable for one run folder


class CountingSerial(SerialBackend):
    """A serial backend that records the size of every batch the driver hands it."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.batches: list[int] = []

    def run(self, batch):
        assert isinstance(batch.trials, list)
        self.batches.append(len(batch.trials))
        super().run(batch)


def test_the_driver_streams_the_grid_to_the_backend_in_bounded_batches(tmp_path, monkeypatch):
    import view_core.campaign.driver as driver

    monkeypatch.setattr(driver, "BATCH_TRIALS", 3)
    small, spec = parse_spec(spec_text(trials=2)), parse_spec(spec_text(trials=4))  # 8, then 16 trials
    first = CountingSerial(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT)
    assert run_campaign(small, backend=first, db_path=tmp_path / "r.db").done == 8 and first.batches == [3, 3, 2]
    # grown to 4 trials a cell: only the 8 new ones are handed over, in batches again, in the grid's order
    grown = CountingSerial(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT)
    summary = run_campaign(spec, backend=grown, db_path=tmp_path / "r.db", extend=True)
    assert (summary.done, summary.skipped) == (8, 8) and grown.batches == [3, 3, 2]
    order = [t.key for t in sorted(rows(tmp_path / "r.db").values(), key=lambda t: t.id)]
    old = {t.key for t in expand(small)}
    assert order[8:] == [t.key for t in expand(spec) if t.key not in old]
    again = CountingSerial(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT)
    assert run_campaign(spec, backend=again, db_path=tmp_path / "r.db").skipped == 16 and again.batches == []
