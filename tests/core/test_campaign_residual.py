"""The residual study's two stages, with a fake residual registered through an injected entry point."""

import hashlib
import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL, fake_registry, trial_row

from view_core.campaign import CampaignError, ResultStore, SerialBackend, parse_spec, run_campaign
from view_core.campaign.residual import training_pairs

SPEC = """
[campaign]
name = "res"
seed = 9
trials = 3

[base]
noise_model = "tanh"
noise_std_m = 0.05

[axes]
task = ["pick", "push"]

[residual]
plugin = "fake"
train_trials = 6
train_variant = "view"

[variants.view]
explorer = "view"

[variants.view-residual]
explorer = "view"
use_residual = true

[report]
compare = ["view", "view-residual"]
"""


def backend():
    return SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT)


def test_train_fit_save_then_evaluate_with_and_without(tmp_path):
    db = tmp_path / "run" / "results.db"
    summary = run_campaign(parse_spec(SPEC), backend=backend(), db_path=db, registry=fake_registry())
    assert summary.stages["train"].done == 6 and summary.stages["main"].done == 12
    (meta,) = summary.residuals
    assert meta["plugin"] == "fake" and meta["used"] == meta["solved"] >= 1
    assert meta["pairs"] == 3 * meta["used"]  # four waypoints per fake trial, the start left out
    with ResultStore(db) as store:
        (art,) = store.artifacts(1)
        path = tmp_path / "run" / art.path
        # named by its content's sha256, relative to the run folder
        assert art.path == f"residual/sha256-{art.sha256}.model" and path.exists()
        assert hashlib.sha256(path.read_bytes()).hexdigest() == art.sha256
        assert json.loads(path.read_text())["fake_residual"] == pytest.approx(meta["stats"]["offset"])
        main = store.trials(1, stage="main")
    with_res = [t for t in main if t.variant == "view-residual"]
    without = [t for t in main if t.variant == "view"]
    assert all(json.loads(t.config_json)["residual_path"] == art.path for t in with_res)
    assert all(f"residual {path.resolve()}" in t.physics_reason for t in with_res)  # the trial read the file here
    assert all(t.residual == "fake" for t in with_res) and all(t.residual is None for t in without)
    # the fake needs half the rollouts with a residual: the study's percentage decrease is visible
    by_slot = {(t.task, t.trial_index): t.rollouts for t in without}
    assert all(t.rollouts == max(1, by_slot[(t.task, t.trial_index)] // 2) for t in with_res)


def test_resuming_reuses_the_saved_residual(tmp_path):
    db = tmp_path / "results.db"
    first = run_campaign(parse_spec(SPEC), backend=backend(), db_path=db, registry=fake_registry())
    with ResultStore(db) as store:
        (art,) = store.artifacts(1)
    mtime = (tmp_path / art.path).stat().st_mtime_ns
    again = run_campaign(parse_spec(SPEC), backend=backend(), db_path=db, registry=fake_registry())
    assert again.skipped == first.done and again.done == 0
    assert again.residuals == first.residuals
    assert (tmp_path / art.path).stat().st_mtime_ns == mtime
    assert any("reused" in n for n in again.notes)


def test_no_solved_training_trial_is_an_error(tmp_path):
    text = SPEC.replace('train_variant = "view"', 'train_variant = "broken"') + (
        '\n[variants.broken]\nexplorer = "view"\nexplorer_params = { behaviour = "raise" }\n'
    )
    spec = parse_spec(text).model_copy(update={"campaign": parse_spec(text).campaign.model_copy(update={"retries": 0})})
    with pytest.raises(CampaignError, match="none of the 6 training trials was solved"):
        run_campaign(spec, backend=backend(), db_path=tmp_path / "r.db", registry=fake_registry())


def test_training_pairs_use_solved_rows_after_the_start():
    def row(success, prior, solution, status="done"):
        wps = {"prior_waypoints_m": prior, "solution_waypoints_m": solution}
        return trial_row(status=status, success=success, waypoints_json=json.dumps(wps), key="k")

    p = [[0, 0, 0], [1, 1, 1], [2, 2, 2]]
    s = [[0, 0, 0], [1.1, 1, 1], [2, 2.2, 2]]
    priors, solved, counts = training_pairs(
        [row(1, p, s), row(0, p, None), row(1, p, s[:2]), row(1, p, s, status="failed")]
    )
    np.testing.assert_array_equal(priors, np.array(p[1:], dtype=float))
    np.testing.assert_array_equal(solved, np.array(s[1:], dtype=float))
    assert counts == {"trials": 4, "solved": 2, "used": 1, "mismatched_rows": 1}


def test_training_pairs_skip_rows_the_solution_holds_at_the_start():
    wps = {
        "prior_waypoints_m": [[0, 0, 0.3], [0.2, 0.1, 0.2], [0.5, 0, 0.1], [0.5, 0, 0.3]],
        # the approach row (1) was held at the start by a direct approach: it says nothing about the correction
        "solution_waypoints_m": [[0, 0, 0.3], [0, 0, 0.3], [0.48, 0.01, 0.07], [0.48, 0.01, 0.22]],
    }
    row = trial_row(status="done", success=1, waypoints_json=json.dumps(wps), key="k")
    priors, solved, counts = training_pairs([row])
    np.testing.assert_array_equal(priors, np.array(wps["prior_waypoints_m"][2:], dtype=float))
    np.testing.assert_array_equal(solved, np.array(wps["solution_waypoints_m"][2:], dtype=float))
    assert counts["used"] == 1


def _identity(db):
    """What a trial's result is (its path on this machine, which the fake records in physics_reason, aside)."""
    with ResultStore(db) as store:
        return [(t.key, t.seed, t.config_hash, t.status, t.success, t.rollouts) for t in store.trials()]


def test_a_run_folder_moved_elsewhere_resumes_with_the_same_configs(tmp_path):
    whole = tmp_path / "whole" / "results.db"
    run_campaign(parse_spec(SPEC), backend=backend(), db_path=whole, registry=fake_registry())
    first = tmp_path / "here" / "results.db"
    run_campaign(parse_spec(SPEC), backend=backend(), db_path=first, registry=fake_registry())
    con = sqlite3.connect(first)  # as if the run had been stopped half way through the evaluation stage
    con.execute(
        "DELETE FROM rollouts WHERE trial_id IN (SELECT id FROM trials WHERE stage = 'main' AND trial_index > 0)"
    )
    con.execute("DELETE FROM trials WHERE stage = 'main' AND trial_index > 0")
    con.commit()
    con.close()
    moved = tmp_path / "there" / "deeper" / "run"
    shutil.copytree(first.parent, moved)
    shutil.rmtree(first.parent)  # the original is gone: nothing may point at it
    summary = run_campaign(parse_spec(SPEC), backend=backend(), db_path=moved / "results.db", registry=fake_registry())
    assert summary.stages["main"].done == 8 and summary.stages["main"].skipped == 4
    assert any("reused" in n for n in summary.notes)
    with ResultStore(moved / "results.db") as store:
        assert len(store.artifacts(1)) == 1
    assert _identity(moved / "results.db") == _identity(whole)


def test_retry_failed_reuses_the_model_the_evaluation_trials_used(tmp_path):
    markers = tmp_path / "markers"
    markers.mkdir()
    flaky = f'explorer_params = {{ behaviour = "flaky", marker_dir = "{markers}" }}'
    text = SPEC.replace('train_variant = "view"', 'train_variant = "trainer"')
    text += f'\n[variants.trainer]\nexplorer = "view"\n{flaky}\n'
    spec = parse_spec(text)
    spec = spec.model_copy(update={"campaign": spec.campaign.model_copy(update={"retries": 0})})
    db = tmp_path / "results.db"
    # the first attempt of every flaky trial fails; the few training trials whose seed repeats one already tried pass
    with pytest.raises(CampaignError, match="none of the 6 training trials was solved"):
        run_campaign(spec, backend=backend(), db_path=db, registry=fake_registry())
    first = run_campaign(spec, backend=backend(), db_path=db, registry=fake_registry(), retry_failed=True)
    with ResultStore(db) as store:
        (art,) = store.artifacts(1)
        used = {t.key: t.config_json for t in store.trials(1, stage="main") if t.residual}
    assert first.stages["train"].done == 6 and used and all(art.path in c for c in used.values())
    # the trainer's main-stage trials failed once; retrying them keeps the model every evaluation trial used
    again = run_campaign(spec, backend=backend(), db_path=db, registry=fake_registry(), retry_failed=True)
    assert again.stages["main"].done == first.stages["main"].failed
    assert any("reused" in n for n in again.notes)
    with ResultStore(db) as store:
        assert [a.sha256 for a in store.artifacts(1)] == [art.sha256]
        rows = store.trials(1, stage="main")
    assert all(art.path in t.config_json for t in rows if t.residual)


def test_a_missing_model_file_is_fitted_again_identically(tmp_path):
    db = tmp_path / "results.db"
    first = run_campaign(parse_spec(SPEC), backend=backend(), db_path=db, registry=fake_registry())
    with ResultStore(db) as store:
        (art,) = store.artifacts(1)
    (tmp_path / art.path).unlink()
    again = run_campaign(parse_spec(SPEC), backend=backend(), db_path=db, registry=fake_registry())
    assert again.done == 0 and again.skipped == first.done
    assert any("fitted again, identical" in n for n in again.notes)
    assert (tmp_path / art.path).is_file()


class _Payload:
    """Unpickling this runs ``Path(marker).touch()``: what a hostile model file would do."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (Path(self.marker),))


def test_a_model_file_carrying_code_is_refused_and_nothing_runs(tmp_path):
    import pickle

    from view_core.campaign.residual import ResidualModel, check_model_loads
    from view_core.errors import ModelFileError
    from view_core.registry import Registry

    marker = tmp_path / "pwned"
    evil = tmp_path / "evil.model"
    evil.write_bytes(pickle.dumps({"format": "x", "state_dict": _Payload(marker)}))
    pickle.loads(evil.read_bytes())  # the payload is live: plain unpickling creates the marker
    assert marker.exists()
    marker.unlink()
    registry = Registry()
    with pytest.raises(ModelFileError):
        registry.load("residuals", "mlp").load(evil)
    model = ResidualModel(name="residual/evil.model", path=evil, sha256="0" * 64, meta={})
    with pytest.raises(CampaignError, match="evil.model: the residual model cannot be loaded by 'mlp'"):
        check_model_loads(model, "mlp", registry)
    assert not marker.exists()


FITS = SPEC.replace('train_variant = "view"', 'train_variant = "view"\nfits = 2')


def test_each_fit_trains_on_its_own_trials_and_evaluates_every_other_trial(tmp_path):
    db = tmp_path / "run" / "results.db"
    summary = run_campaign(parse_spec(FITS), backend=backend(), db_path=db, registry=fake_registry())
    assert summary.stages["train"].done == 12 and summary.stages["main"].done == 12
    assert [m["fit_index"] for m in summary.residuals] == [0, 1]
    assert summary.residuals[0]["seed"] != summary.residuals[1]["seed"]
    assert summary.residuals[0]["trained_on"] != summary.residuals[1]["trained_on"]
    with ResultStore(db) as store:
        arts = {a.name: a for a in store.artifacts(1)}
        train = store.trials(1, stage="train")
        main = store.trials(1, stage="main")
    assert sorted(arts) == ["residual", "residual-1"]
    # the fits take turns over the training indices, and each cycles over both tasks
    for fit in (0, 1):
        tasks = [t.task for t in sorted(train, key=lambda t: t.trial_index) if t.trial_index % 2 == fit]
        assert tasks == ["pick", "push"] * 3
    # evaluation trial i uses fit i % 2; the arm without the residual is untouched
    for t in main:
        path = json.loads(t.config_json).get("residual_path")
        if t.variant == "view-residual":
            assert path == arts["residual" if t.trial_index % 2 == 0 else "residual-1"].path
        else:
            assert path is None


def test_one_fit_keeps_the_stored_form_and_the_trials_of_a_spec_without_fits():
    from view_core.campaign import expand, expand_training

    plain, one = (
        parse_spec(SPEC),
        parse_spec(SPEC.replace('train_variant = "view"', 'train_variant = "view"\nfits = 1')),
    )
    assert one.to_json() == plain.to_json() and one.digest() == plain.digest()
    assert [(t.key, t.seed) for t in expand_training(one)] == [(t.key, t.seed) for t in expand_training(plain)]
    assert expand(one, residual_path="r.model") == expand(plain, residual_path="r.model")
    two = parse_spec(FITS)
    assert two.digest() != plain.digest() and len(expand_training(two)) == 12
    # the first fit's trials are a one-fit study's first trials, seeds and all
    first = {t.key: t.seed for t in expand_training(plain)}
    assert all(first.get(t.key, t.seed) == t.seed for t in expand_training(two))


def test_a_fit_count_that_does_not_match_the_models_given_is_refused():
    from view_core.campaign import expand
    from view_core.errors import ConfigError

    with pytest.raises(ConfigError, match="residual.fits: 2 fits, but 3 models were given"):
        expand(parse_spec(FITS), residual_path=["a", "b", "c"])


def test_resuming_a_multi_fit_study_reuses_every_fit(tmp_path):
    db = tmp_path / "results.db"
    first = run_campaign(parse_spec(FITS), backend=backend(), db_path=db, registry=fake_registry())
    again = run_campaign(parse_spec(FITS), backend=backend(), db_path=db, registry=fake_registry())
    assert again.done == 0 and again.residuals == first.residuals
    assert sum("reused" in n for n in again.notes) == 2
    assert any(n.startswith("residual model 1 ") for n in again.notes)
