import dataclasses
import hashlib
import sqlite3

import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL, fake_trial

from view_core.campaign import ResultStore, SerialBackend, TrialRecord, expand, parse_spec, run_campaign
from view_core.campaign.rows import (
    ArtifactRow,
    CampaignRow,
    GraspAgreementRow,
    RolloutRow,
    RunRow,
    TrialRow,
    column_names,
)
from view_core.campaign.store import ResultReader
from view_core.campaign.store_schema import ROLLOUT_COLUMNS, ROLLOUT_COLUMNS_V2, SCHEMA_VERSION, migrate
from view_core.errors import ConfigError
from view_core.learn import RolloutRecord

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


@pytest.mark.parametrize(("version", "who"), [(99, "a newer viewil"), (4, "a newer viewil"), (1, "an older viewil")])
def test_a_database_of_another_schema_version_is_refused_naming_the_file(tmp_path, version, who):
    db = tmp_path / "old.db"
    con = sqlite3.connect(db)
    con.execute(f"PRAGMA user_version = {version}")
    con.close()
    before = db.read_bytes()
    match = f"schema version {version}; this viewil reads versions 2 to 3 .*{who}"
    with pytest.raises(ConfigError, match=match) as info:
        ResultStore(db)
    assert info.value.source == str(db) and info.value.key == "db"
    assert db.read_bytes() == before
    with pytest.raises(ConfigError, match=match):
        ResultReader(db)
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


# schema 3: the camera observer's grasp signal beside the physics judge's ------------------------------------------
def as_schema_2(db):
    """The file as schema 2 wrote it: the rollouts table without the two columns schema 3 added, user_version 2."""
    con = sqlite3.connect(db)
    con.execute("ALTER TABLE rollouts DROP COLUMN occluded_rows")
    con.execute("ALTER TABLE rollouts DROP COLUMN holding_physics")
    con.execute("PRAGMA user_version = 2")
    con.commit()
    assert tuple(r[1] for r in con.execute("PRAGMA table_info(rollouts)")) == ROLLOUT_COLUMNS_V2
    con.close()


def user_version(db):
    con = sqlite3.connect(db)
    try:
        return con.execute("PRAGMA user_version").fetchone()[0]
    finally:
        con.close()


def identity(store):
    """What must survive an upgrade: every trial's row, every campaign's spec digest, the rollouts but the new two."""
    trials = [dataclasses.astuple(t) for t in store.trials()]
    digests = [(c.name, c.spec_digest, c.spec_toml) for c in store.campaigns()]
    rollouts = [dataclasses.astuple(r)[:-2] for r in store.rollouts()]
    return trials, digests, rollouts


def test_a_schema_2_database_is_read_as_it_is_and_upgraded_by_the_writer_keeping_its_hashes(tmp_path):
    db = tmp_path / "r.db"
    run_campaign(spec(), backend=backend(), db_path=db)
    with ResultStore(db) as store:
        before = identity(store)
        hashes = {t.key: (t.config_hash, t.seed) for t in store.trials()}
    as_schema_2(db)
    file_bytes = hashlib.sha256(db.read_bytes()).hexdigest()

    with ResultReader(db) as reader:  # read-only: the old file stays as it is
        assert identity(reader) == before
        assert {(r.holding_physics, r.occluded_rows) for r in reader.rollouts()} == {(None, None)}
        (row,) = reader.grasp_agreement()
        assert row.rollouts == len(before[2]) and row.with_vision == 0 and row.agreement is None
    assert hashlib.sha256(db.read_bytes()).hexdigest() == file_bytes and user_version(db) == 2

    with ResultStore(db) as store:
        assert store.upgraded_from == 2
        assert identity(store) == before
        assert {t.key: (t.config_hash, t.seed) for t in store.trials()} == hashes
        assert {(r.holding_physics, r.occluded_rows) for r in store.rollouts()} == {(None, None)}  # not recorded
    assert user_version(db) == SCHEMA_VERSION == 3
    con = sqlite3.connect(db)
    assert tuple(r[1] for r in con.execute("PRAGMA table_info(rollouts)")) == ROLLOUT_COLUMNS
    con.close()
    with ResultStore(db) as store:
        assert store.upgraded_from is None and store.integrity_check() == "ok"

    # the stored hashes still match: resuming skips every trial, growing the campaign writes the new ones
    again = run_campaign(spec(), backend=backend(), db_path=db)
    assert (again.done, again.skipped) == (0, 6)
    grown = run_campaign(spec(trials=4), backend=backend(), db_path=db, extend=True)
    assert (grown.done, grown.skipped) == (2, 6)
    with ResultStore(db) as store:
        old = {r.key for r in store.rollouts() if r.occluded_rows is None}
        new = [r for r in store.rollouts() if r.occluded_rows is not None]
        assert old == set(hashes) and new and {(r.holding_physics, r.occluded_rows) for r in new} == {(None, 0)}


def test_a_schema_2_file_that_is_not_one_is_refused_and_left_at_version_2(tmp_path):
    db = tmp_path / "r.db"
    run_campaign(spec(), backend=backend(), db_path=db)
    as_schema_2(db)
    con = sqlite3.connect(db)
    con.execute("ALTER TABLE rollouts DROP COLUMN wall_s")
    con.commit()
    con.close()
    with pytest.raises(ConfigError, match="not a viewil results database of schema 2 .table rollouts has columns"):
        ResultStore(db)
    assert user_version(db) == 2
    con = sqlite3.connect(db)
    assert "holding_physics" not in {r[1] for r in con.execute("PRAGMA table_info(rollouts)")}
    con.close()


def test_an_upgrade_another_writer_made_meanwhile_is_not_made_twice(tmp_path):
    db = tmp_path / "r.db"
    run_campaign(spec(), backend=backend(), db_path=db)
    as_schema_2(db)
    late = sqlite3.connect(db, isolation_level=None)  # opened while the file was at version 2
    with ResultStore(db) as store:
        assert store.upgraded_from == 2
    assert migrate(db, late) is None  # the version is read again inside its transaction
    late.close()
    assert user_version(db) == 3


def vision_log(signals):
    """Rollout records from (holding_grasp, holding_physics, occluded_rows) triples."""
    return [
        RolloutRecord(
            index=i,
            subtask=0,
            phase="grasp",
            rewards=[-1.0, -0.5],
            score=-0.5,
            positions_m=[[0.5, 0.0, 0.2], [0.5, 0.1, 0.2]],
            holding_grasp=vision,
            physics_success=False,
            object_lost=False,
            sim_steps=10,
            wall_s=0.01,
            holding_physics=physics,
            occluded_rows=occluded,
        )
        for i, (vision, physics, occluded) in enumerate(signals)
    ]


def with_log(trial, log):
    rec = record(trial)
    result = dataclasses.replace(rec.result, log=log, rollouts=len(log))
    return dataclasses.replace(rec, result=result)


def test_the_vision_and_physics_signals_round_trip(tmp_path):
    s = spec()
    trial = expand(s)[0]
    signals = [(True, True, 0), (True, False, 2), (False, True, 1), (False, False, 0), (True, None, 0)]
    with ResultStore(tmp_path / "r.db") as store:
        cid = store.ensure_campaign(s, expected={"main": 6})
        assert store.write_trial(cid, None, trial, with_log(trial, vision_log(signals)), label="v")
        rows = store.rollouts(cid)
    assert [(r.holding_grasp, r.holding_physics, r.occluded_rows) for r in rows] == [
        (int(v), None if p is None else int(p), o) for v, p, o in signals
    ]
    with ResultReader(tmp_path / "r.db") as reader:
        assert reader.rollouts(cid) == rows


TWO_VARIANTS = """
[campaign]
name = "vision"
seed = 5
trials = 2

[axes]
task = ["pick", "push"]

[variants.state]
explorer = "view"

[variants.camera]
explorer = "viewil"
"""


def test_grasp_agreement_counts_per_variant_and_task(tmp_path):
    s = parse_spec(TWO_VARIANTS)
    # camera: pick trials agree twice, vision-only once; push trials physics-only once, agree once; occlusions
    camera = {
        "pick": [(True, True, 0), (False, False, 3), (True, False, 1)],
        "push": [(False, True, 0), (True, True, 2)],
    }
    with ResultStore(tmp_path / "r.db") as store:
        cid = store.ensure_campaign(s, expected={"main": 8})
        for trial in expand(s):
            if trial.variant == "camera":
                log = vision_log(camera[trial.config.task])
            else:
                log = vision_log([(True, None, 0), (False, None, 0)])  # the state observer: no vision signal
            assert store.write_trial(cid, None, trial, with_log(trial, log), label=trial.variant)
        per_variant = {r.variant: r for r in store.grasp_agreement(cid)}
        per_task = {(r.variant, r.task): r for r in store.grasp_agreement(cid, by_task=True)}
        assert store.grasp_agreement(cid, stage="train") == []
    cam = per_variant["camera"]
    # two trials per task: every count doubles
    assert cam == GraspAgreementRow(
        campaign="vision",
        stage="main",
        variant="camera",
        task=None,
        rollouts=10,
        with_vision=10,
        agree=6,
        vision_only=2,
        physics_only=2,
        occluded_rows=12,
        occluded_rollouts=6,
    )
    assert cam.disagree == 4 and cam.agreement == pytest.approx(0.6)
    state = per_variant["state"]
    assert (state.rollouts, state.with_vision, state.agree, state.disagree, state.occluded_rows) == (8, 0, 0, 0, 0)
    assert state.agreement is None
    pick, push = per_task[("camera", "pick")], per_task[("camera", "push")]
    assert (pick.rollouts, pick.agree, pick.vision_only, pick.physics_only, pick.occluded_rows) == (6, 4, 2, 0, 8)
    assert (push.rollouts, push.agree, push.vision_only, push.physics_only, push.occluded_rows) == (4, 2, 0, 2, 4)
    assert set(per_task) == {(v, t) for v in ("camera", "state") for t in ("pick", "push")}
