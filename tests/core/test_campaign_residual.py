"""The residual study's two stages, with a fake residual registered through an injected entry point."""

import json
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
    meta = summary.residual
    assert meta is not None and meta["plugin"] == "fake" and meta["used"] == meta["solved"] >= 1
    assert meta["pairs"] == 3 * meta["used"]  # four waypoints per fake trial, the start left out
    with ResultStore(db) as store:
        (art,) = store.artifacts(1)
        path = Path(art.path)
        assert path.parent == (tmp_path / "run" / "residual").resolve() and path.exists()
        assert json.loads(path.read_text())["fake_residual"] == pytest.approx(meta["stats"]["offset"])
        main = store.trials(1, stage="main")
    with_res = [t for t in main if t.variant == "view-residual"]
    without = [t for t in main if t.variant == "view"]
    assert all(json.loads(t.config_json)["residual_path"] == str(path) for t in with_res)
    assert all(t.residual == "fake" for t in with_res) and all(t.residual is None for t in without)
    # the fake needs half the rollouts with a residual: the study's percentage decrease is visible
    by_slot = {(t.task, t.trial_index): t.rollouts for t in without}
    assert all(t.rollouts == max(1, by_slot[(t.task, t.trial_index)] // 2) for t in with_res)


def test_resuming_reuses_the_saved_residual(tmp_path):
    db = tmp_path / "results.db"
    first = run_campaign(parse_spec(SPEC), backend=backend(), db_path=db, registry=fake_registry())
    with ResultStore(db) as store:
        (art,) = store.artifacts(1)
    mtime = Path(art.path).stat().st_mtime_ns
    again = run_campaign(parse_spec(SPEC), backend=backend(), db_path=db, registry=fake_registry())
    assert again.skipped == first.done and again.done == 0
    assert again.residual == first.residual
    assert Path(art.path).stat().st_mtime_ns == mtime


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
