import dataclasses
import sqlite3

import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL, fake_trial

from view_core.campaign import ResultStore, SerialBackend, TrialRecord, expand, parse_spec, run_campaign
from view_core.campaign.rows import ArtifactRow, CampaignRow, RolloutRow, RunRow, TrialRow, column_names
from view_core.errors import ConfigError

SPEC = """
[campaign]
name = "store"
seed = 11
trials = 3
retries = 1

[base]
noise_model = "gaussian"

[axes]
task = ["pick", "move"]

[variants.view]
explorer = "view"
{extra}
"""


def spec(extra="", trials=3):
    return parse_spec(SPEC.format(extra=extra)).with_trials(trials)


def backend():
    return SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT)


def record(trial):
    result = fake_trial(trial.config, trial.seed)
    return TrialRecord(status="done", result=result, error=None, attempts=1, node="n", worker_pid=1)


def table(db):
    with ResultStore(db) as store:
        return [(t.key, t.seed, t.status, t.success, t.rollouts) for t in store.trials()]


def test_schema_wal_and_integrity(tmp_path):
    with ResultStore(tmp_path / "r.db") as store:
        mode = store._db.execute("PRAGMA journal_mode").fetchone()[0]
        assert mode == "wal"
        assert store.integrity_check() == "ok"
        names = {r[0] for r in store._db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        assert {"campaigns", "runs", "trials", "rollouts", "artifacts"} <= names


def test_a_trial_is_written_once_with_its_rollouts(tmp_path):
    s = spec()
    trial = expand(s)[0]
    with ResultStore(tmp_path / "r.db") as store:
        cid = store.ensure_campaign(s, expected={"main": 6})
        rec = record(trial)
        assert store.write_trial(cid, None, trial, rec, label="VIEW")
        assert not store.write_trial(cid, None, trial, rec, label="VIEW")  # a second write is refused
        rows = store.trials(cid)
        assert len(rows) == 1 and rows[0].key == trial.key and rows[0].label == "VIEW"
        assert rows[0].config_hash == trial.config.digest() and rows[0].seed == trial.seed
        assert len(store.rollouts(cid)) == rows[0].rollouts == len(rec.result.log)


def test_a_failing_write_leaves_nothing_behind(tmp_path):
    s = spec()
    trial = expand(s)[0]
    rec = record(trial)
    last = rec.result.log[-1]
    rec.result.log[-1] = dataclasses.replace(last, score="not a number")  # the last rollout row cannot be converted
    with ResultStore(tmp_path / "r.db") as store:
        cid = store.ensure_campaign(s, expected={"main": 6})
        with pytest.raises(ValueError):
            store.write_trial(cid, None, trial, rec, label="v")
        assert store.trials(cid) == [] and store.rollouts(cid) == []


def test_run_then_resume_skips_finished_trials(tmp_path):
    db = tmp_path / "r.db"
    first = run_campaign(spec(trials=2), backend=backend(), db_path=db)
    assert (first.done, first.failed, first.skipped) == (4, 0, 0)
    second = run_campaign(spec(trials=3), backend=backend(), db_path=db, extend=True)
    assert (second.done, second.skipped) == (2, 4)
    third = run_campaign(spec(trials=3), backend=backend(), db_path=db)
    assert (third.done, third.skipped) == (0, 6)
    rows = table(db)
    assert len(rows) == len({r[0] for r in rows}) == 6
    with ResultStore(db) as store:
        runs = store.runs(1)
        assert [r.trials_done for r in runs] == [4, 2, 0] and all(r.finished_at for r in runs)
        assert [r.status for r in runs] == ["finished"] * 3
        assert [r.extension and r.extension["campaign.trials"] for r in runs] == [None, [2, 3], None]


def test_resume_gives_the_same_table_as_one_run(tmp_path):
    run_campaign(spec(trials=1), backend=backend(), db_path=tmp_path / "a.db")
    run_campaign(spec(trials=3), backend=backend(), db_path=tmp_path / "a.db", extend=True)
    run_campaign(spec(trials=3), backend=backend(), db_path=tmp_path / "b.db")
    assert table(tmp_path / "a.db") == table(tmp_path / "b.db")


def test_a_changed_configuration_is_refused(tmp_path):
    db = tmp_path / "r.db"
    run_campaign(spec(), backend=backend(), db_path=db)
    with pytest.raises(ConfigError, match="holds results of another spec .variants.view.budget: None -> 50") as info:
        run_campaign(spec(extra="budget = 50"), backend=backend(), db_path=db, extend=True)
    assert info.value.key == "campaign.name" and "a new name, or use another --db" in str(info.value)
    assert len(table(db)) == 6
    with ResultStore(db) as store:
        (c,) = store.campaigns()
        assert "budget" not in c.spec_toml  # the stored spec is still the one the results came from


def test_failed_trials_are_kept_unless_retried(tmp_path):
    db = tmp_path / "r.db"
    marker = tmp_path / "markers"
    marker.mkdir()
    # every attempt fails the first time it is seen: with retries = 0 the trial is recorded failed
    flaky = f'explorer_params = {{ behaviour = "flaky", marker_dir = "{marker}" }}'
    s = spec(extra=flaky).model_copy(update={"campaign": spec().campaign.model_copy(update={"retries": 0})})
    first = run_campaign(s, backend=backend(), db_path=db)
    assert first.failed == 6
    again = run_campaign(s, backend=backend(), db_path=db)
    assert (again.done, again.failed, again.skipped) == (0, 0, 6)
    retried = run_campaign(s, backend=backend(), db_path=db, retry_failed=True)
    assert (retried.done, retried.failed) == (6, 0)
    rows = table(db)
    assert len(rows) == 6 and {r[2] for r in rows} == {"done"}
    con = sqlite3.connect(db)
    assert (
        con.execute(
            "SELECT COUNT(*) FROM rollouts r LEFT JOIN trials t ON t.id = r.trial_id WHERE t.id IS NULL"
        ).fetchone()[0]
        == 0
    )


def test_campaign_row_and_run_metadata(tmp_path):
    db = tmp_path / "r.db"
    run_campaign(spec(), backend=backend(), db_path=db)
    with ResultStore(db) as store:
        (c,) = store.campaigns()
        assert c.name == "store" and c.seed == 11 and c.trials_per_cell == 3
        assert "[campaign]" in c.spec_toml
        (run,) = store.runs(c.id)
        assert run.backend == "serial" and run.trials_done == 6
        assert '"versions"' in run.meta_json and '"machine"' in run.meta_json
        assert store.counts(c.id) == {"main": {"done": 6, "failed": 0}}


@pytest.mark.parametrize(("version", "who"), [(99, "a newer viewil"), (1, "an older viewil")])
def test_a_database_of_another_schema_version_is_refused_naming_the_file(tmp_path, version, who):
    db = tmp_path / "old.db"
    con = sqlite3.connect(db)
    con.execute(f"PRAGMA user_version = {version}")
    con.close()
    before = db.read_bytes()
    with pytest.raises(ConfigError, match=f"schema version {version}; this viewil reads version 2 .*{who}") as info:
        ResultStore(db)
    assert info.value.source == str(db) and info.value.key == "db"
    assert db.read_bytes() == before


def test_row_dataclasses_have_the_columns_of_their_tables(tmp_path):
    s = spec()
    db = tmp_path / "r.db"
    run_campaign(s, backend=backend(), db_path=db)
    con = sqlite3.connect(db)
    for table, cls in (("campaigns", CampaignRow), ("runs", RunRow), ("trials", TrialRow), ("artifacts", ArtifactRow)):
        assert column_names(cls) == [r[1] for r in con.execute(f"PRAGMA table_info({table})")], table
    con.close()
    with ResultStore(db) as store:
        (c,) = store.campaigns()
        trials, rollouts = store.trials(c.id), store.rollouts(c.id)
        assert isinstance(c, CampaignRow) and c.expected == {"main": 6, "train": 0}
        assert all(isinstance(t, TrialRow) for t in trials) and all(isinstance(r, RolloutRow) for r in rollouts)
        assert {r.phase for r in rollouts} <= {"grasp", "task"} and trials[0].cell in (
            {"task": "pick"},
            {"task": "move"},
        )
        assert sum(t.rollouts for t in trials) == len(rollouts)
        with pytest.raises(dataclasses.FrozenInstanceError):
            trials[0].status = "failed"
