"""One experiment per database: the run lease, the spec digest checked in every trial write, changes refused and
extensions recorded, results that cannot be stored, run counters and signals."""

import math
import os
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL, fake_trial
from integrity_fakes import NAN_TRIAL, SIGNAL_TRIAL
from plugin_fakes import write_distribution

from view_core.campaign import ResultStore, SerialBackend, TrialRecord, expand, parse_spec, run_campaign
from view_core.campaign.driver import RunInterrupted, compare_specs
from view_core.campaign.store import LeaseHeld
from view_core.errors import ConfigError
from view_core.report import write_report

SPEC = """
[campaign]
name = "integrity"
seed = 5
trials = 2
retries = 0

[base]
budget = {budget}

[axes]
task = {tasks}

[variants.view]
explorer = "view"
{extra}
"""


def spec(budget=40, tasks='["pick", "move"]', extra="", trials=None):
    s = parse_spec(SPEC.format(budget=budget, tasks=tasks, extra=extra))
    return s if trials is None else s.with_trials(trials)


def backend(trial_fn=FAKE_TRIAL):
    return SerialBackend(trial_fn=trial_fn, robot_factory=FAKE_ROBOT)


def rows(db):
    con = sqlite3.connect(db)
    try:
        return con.execute("SELECT key, seed, status, rollouts, config_hash FROM trials ORDER BY key").fetchall()
    finally:
        con.close()


def plant_lease(db, *, pid, host, heartbeat_age_s=0.0, campaign="integrity"):
    """A lease row as another driver would have left it (the schema created first by a writer)."""
    ResultStore(db).close()
    con = sqlite3.connect(db)
    now = time.time()
    con.execute(
        "INSERT INTO lease (id, token, campaign, run_id, pid, host, acquired_at, heartbeat_at)"
        " VALUES (1, 'other', ?, NULL, ?, ?, ?, ?)",
        (campaign, pid, host, now - heartbeat_age_s, now - heartbeat_age_s),
    )
    con.commit()
    con.close()


def dead_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


# the lease ---------------------------------------------------------------------------------------------------------
def test_a_second_driver_is_refused_naming_the_holder(tmp_path):
    db = tmp_path / "r.db"
    with ResultStore(db) as holder:
        assert holder.acquire_lease("integrity") is None
        t0 = time.monotonic()
        with pytest.raises(LeaseHeld, match=f"in use by campaign 'integrity' by pid {os.getpid()} on"):
            run_campaign(spec(), backend=backend(), db_path=db)
        assert time.monotonic() - t0 < 5
        assert holder.campaigns() == [] and rows(db) == []  # the refused driver wrote nothing
    # released on close: the next driver runs
    assert run_campaign(spec(), backend=backend(), db_path=db).done == 4
    with ResultStore(db) as store:
        assert store.lease() is None


def test_a_live_lease_on_another_host_is_refused(tmp_path):
    db = tmp_path / "r.db"
    plant_lease(db, pid=1, host="elsewhere", heartbeat_age_s=5)
    with pytest.raises(LeaseHeld, match="by pid 1 on host elsewhere .heartbeat 5 s ago") as info:
        run_campaign(spec(), backend=backend(), db_path=db)
    assert info.value.holder.host == "elsewhere" and info.value.source == str(db)


@pytest.mark.parametrize("stale", ["dead pid", "old heartbeat"])
def test_a_stale_lease_is_taken_over_with_a_note(tmp_path, stale):
    db = tmp_path / "r.db"
    if stale == "dead pid":
        plant_lease(db, pid=dead_pid(), host=socket.gethostname())
        why = "is no longer running"
    else:
        plant_lease(db, pid=1, host="elsewhere", heartbeat_age_s=500)
        why = "sent no heartbeat for 500 s"
    notes = []
    summary = run_campaign(spec(), backend=backend(), db_path=db, notify=notes.append, lease_timeout_s=120)
    assert summary.done == 4
    assert len(notes) == 1 and "took over the stale lease" in notes[0] and why in notes[0]
    assert summary.notes == notes


def test_the_heartbeat_is_renewed_while_the_lease_is_held(tmp_path):
    db = tmp_path / "r.db"
    with ResultStore(db, lease_timeout_s=0.5) as store:
        store.acquire_lease("integrity")
        first = store.lease().heartbeat_at
        time.sleep(0.3)
        assert store.lease().heartbeat_at > first
        # a second driver with the same timeout still sees a live holder
        with pytest.raises(LeaseHeld):
            run_campaign(spec(), backend=backend(), db_path=db, lease_timeout_s=0.5)


def test_a_store_that_lost_its_lease_writes_nothing(tmp_path):
    db = tmp_path / "r.db"
    s = spec()
    trial = expand(s)[0]
    record = TrialRecord(status="done", result=fake_trial(trial.config, trial.seed), error=None, attempts=1)
    with ResultStore(db) as store:
        store.acquire_lease("integrity")
        cid = store.ensure_campaign(s, expected={"main": 4})
        con = sqlite3.connect(db)
        con.execute("UPDATE lease SET token = 'thief'")
        con.commit()
        con.close()
        with pytest.raises(LeaseHeld, match="lost its run lease"):
            store.write_trial(cid, None, trial, record, label="v")
        assert store.trials(cid) == []


def test_the_stored_spec_digest_is_checked_in_the_write(tmp_path):
    db = tmp_path / "r.db"
    s = spec()
    trial = expand(s)[0]
    record = TrialRecord(status="done", result=fake_trial(trial.config, trial.seed), error=None, attempts=1)
    with ResultStore(db) as store:
        cid = store.ensure_campaign(s, expected={"main": 4})
        with pytest.raises(ConfigError, match="was planned from spec 0000000000000000, but the stored spec is"):
            store.write_trial(cid, None, trial, record, label="v", spec_digest="0" * 16)
        assert store.trials(cid) == [] and store.rollouts(cid) == []
        assert store.write_trial(cid, None, trial, record, label="v", spec_digest=s.digest())


def test_two_drivers_started_together_one_runs_the_other_exits_naming_it(tmp_path):
    path = tmp_path / "s.toml"
    text = SPEC.format(budget=40, tasks='["pick", "move"]', extra="explorer_params = { sleep_s = 0.3 }")
    path.write_text(text.replace('explorer = "view"', 'explorer = "fake"'))
    db = tmp_path / "r.db"
    cmd = [sys.executable, "-m", "view_core.cli", "campaign", "run", str(path), "--db", str(db), "--backend"]
    cmd += ["serial", "--no-progress", "--trial-fn", FAKE_TRIAL, "--robot-factory", FAKE_ROBOT]
    path_dirs = [str(Path(__file__).resolve().parent), str(write_distribution(tmp_path / "dist"))]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path_dirs), "OMP_NUM_THREADS": "1"}
    procs = [subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=120)[1] for p in procs]
    assert sorted(p.returncode for p in procs) == [0, 2], outs
    winner, loser = (0, 1) if procs[0].returncode == 0 else (1, 0)
    (message,) = [line for line in outs[loser].splitlines() if line.startswith("viewil:")]  # one line
    assert "in use by" in message and f"pid {procs[winner].pid} on host {socket.gethostname()}" in message
    assert "Traceback" not in outs[loser]
    assert [r[2] for r in rows(db)] == ["done"] * 4


# one experiment per campaign name ------------------------------------------------------------------------------------
def test_a_smaller_trials_override_leaves_the_stored_spec_alone(tmp_path):
    db = tmp_path / "r.db"
    run_campaign(spec(), backend=backend(), db_path=db)
    with ResultStore(db) as store:
        before = store.campaign("integrity")
    again = run_campaign(spec(trials=1), backend=backend(), db_path=db)
    assert (again.done, again.skipped) == (0, 2)
    with ResultStore(db) as store:
        after = store.campaign("integrity")
        assert (after.spec_json, after.spec_digest, after.expected_json, after.trials_per_cell) == (
            before.spec_json,
            before.spec_digest,
            before.expected_json,
            2,
        )
        assert [r.spec_digest for r in store.runs(after.id)] == [before.spec_digest] * 2


@pytest.mark.parametrize(
    ("changed", "what"),
    [
        (dict(budget=30), "base.budget: 40 -> 30"),
        (dict(tasks='["pick"]'), "axes.task: value move removed"),
        (dict(extra="explorer_params = { sleep_s = 0.0 }"), "variants.view.explorer_params"),
        (dict(extra='[variants.other]\nexplorer = "prior"\n[variants.view2]\nexplorer = "view"'), None),
    ],
)
def test_a_changed_spec_is_refused_before_anything_runs(tmp_path, changed, what):
    db = tmp_path / "r.db"
    run_campaign(spec(), backend=backend(), db_path=db)
    stored = rows(db)
    if what is None:  # a variant renamed: the old one is gone
        text = SPEC.format(budget=40, tasks='["pick", "move"]', extra="").replace("variants.view]", "variants.v2]")
        new = parse_spec(text)
        what = "variants.view: removed"
    else:
        new = spec(**changed)
    with pytest.raises(ConfigError, match="holds results of another spec") as info:
        run_campaign(new, backend=backend(), db_path=db, extend=True)
    assert what in str(info.value) and "a new name, or use another --db" in str(info.value)
    assert rows(db) == stored
    with ResultStore(db) as store:
        (c,) = store.campaigns()
        assert '"budget": 40' in c.spec_json and len(store.runs(c.id)) == 1


def test_growing_a_campaign_is_an_explicit_recorded_extension(tmp_path):
    db = tmp_path / "r.db"
    run_campaign(spec(), backend=backend(), db_path=db)
    grown = spec(tasks='["pick", "move", "push"]', extra='[variants.prior]\nexplorer = "prior"', trials=3)
    with pytest.raises(ConfigError, match="grows campaign 'integrity' .axes.task . push; variants . prior; "):
        run_campaign(grown, backend=backend(), db_path=db)
    assert len(rows(db)) == 4
    summary = run_campaign(grown, backend=backend(), db_path=db, extend=True)
    assert (summary.done, summary.skipped) == (3 * 3 * 2 - 4, 4)
    with ResultStore(db) as store:
        (c,) = store.campaigns()
        assert c.spec_digest == grown.digest() and c.expected["main"] == 18
        first, second = store.runs(c.id)
        assert first.extension is None
        assert second.extension["axes"] == {"task": ["push"]} and second.extension["variants"] == ["prior"]
        assert second.extension["campaign.trials"] == [2, 3] and second.extension["from"] == first.spec_digest
    # the same rows as one run of the grown spec
    run_campaign(grown, backend=backend(), db_path=tmp_path / "one.db")
    assert rows(db) == rows(tmp_path / "one.db")
    # and the report's runs table says which run grew the campaign, and how
    files = write_report(db, tmp_path / "report")
    text = files.markdown.read_text()
    (line,) = [row for row in text.splitlines() if "extension:" in row]
    assert line.startswith("| 2 |") and "finished; extension: axes.task + push;" in line
    assert "variants + prior" in line and "campaign.trials 2 -> 3" in line


def test_compare_specs_relations():
    base = spec().to_json()
    assert compare_specs(base, spec()).relation == "same"
    assert compare_specs(base, spec(trials=1)).relation == "subset"
    assert compare_specs(base, spec(trials=5)).relation == "extension"
    assert compare_specs(base, spec(tasks='["move", "pick"]')).relation == "same"  # order is not identity
    mixed = compare_specs(base, spec(tasks='["pick", "move", "push"]', trials=1))
    assert mixed.relation == "change" and "fewer" in mixed.changes[0]


# results that cannot be stored, counters, signals ------------------------------------------------------------------
@pytest.mark.parametrize(("param", "error"), [("nan", "the score is NaN"), ("huge", "cannot be stored")])
def test_a_result_that_cannot_be_stored_is_a_failed_trial_and_the_campaign_goes_on(tmp_path, param, error):
    db = tmp_path / "r.db"
    extra = f'[variants.bad]\nexplorer = "view"\nexplorer_params = {{ {param} = true }}'
    summary = run_campaign(spec(extra=extra), backend=backend(NAN_TRIAL), db_path=db)
    assert (summary.done, summary.failed) == (4, 4)
    with ResultStore(db) as store:
        trials = store.trials(1)
        bad = [t for t in trials if t.variant == "bad"]
        assert all(t.status == "failed" and error in t.error and t.rollouts is None for t in bad)
        assert all(t.status == "done" for t in trials if t.variant == "view")
        assert all(not math.isnan(r.score) for r in store.rollouts(1))
        (run,) = store.runs(1)
        assert (run.trials_done, run.trials_failed, run.status) == (4, 4, "finished")


def test_run_counters_are_updated_as_trials_are_written(tmp_path):
    db = tmp_path / "r.db"
    seen = []

    def observe(state):
        if state.last is None or (seen and seen[-1][0] == state.done):
            return
        con = sqlite3.connect(db)
        seen.append((state.done, con.execute("SELECT trials_done, status FROM runs").fetchone()))
        con.close()

    run_campaign(spec(), backend=backend(), db_path=db, observer=observe)
    assert [n for n, _ in seen] == [1, 2, 3, 4]
    assert all(row == (n, "running") for n, row in seen)


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGINT"])
def test_a_signal_stops_the_run_and_marks_it_interrupted(tmp_path, signame):
    db = tmp_path / "r.db"
    markers = tmp_path / "m"
    markers.mkdir()
    extra = f'explorer_params = {{ marker_dir = "{markers}", signal = "{signame}", signal_after = 3 }}'
    s = spec(extra=extra)
    b = backend(SIGNAL_TRIAL)
    with pytest.raises(RunInterrupted, match=signame):
        run_campaign(s, backend=b, db_path=db)
    assert b.worker._robot is None  # the backend was closed
    with ResultStore(db) as store:
        (run,) = store.runs(1)
        assert (run.status, run.reason, run.trials_done) == ("interrupted", f"stopped by {signame}", 2)
        assert run.finished_at is not None and store.lease() is None
    assert len(rows(db)) == 2
    resumed = run_campaign(s, backend=backend(SIGNAL_TRIAL), db_path=db)
    assert (resumed.done, resumed.skipped) == (2, 2)
