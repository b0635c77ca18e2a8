import csv
import json

import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL
from plugin_fakes import FAKE_PLUGINS_TOML, write_distribution

from view_core.cli import main

SPEC = """
[campaign]
name = "cli"
seed = 2
trials = 3

[axes]
task = ["pick", "push"]

[variants.view]
explorer = "view"

[variants.prior]
explorer = "prior"
"""


@pytest.fixture
def spec_path(tmp_path):
    path = tmp_path / "cli.toml"
    path.write_text(SPEC)
    return path


def run(spec_path, db, *extra):
    return main(
        [
            "campaign",
            "run",
            str(spec_path),
            "--db",
            str(db),
            "--backend",
            "serial",
            "--trial-fn",
            FAKE_TRIAL,
            "--robot-factory",
            FAKE_ROBOT,
            *extra,
        ]
    )


def test_run_status_export_report(spec_path, tmp_path, capsys):
    db = tmp_path / "run" / "results.db"
    assert run(spec_path, db, "--no-progress") == 0
    err = capsys.readouterr().err
    assert "12 done, 0 failed, 0 already in the database" in err

    assert main(["campaign", "status", "--db", str(db), "--json"]) == 0
    (status,) = json.loads(capsys.readouterr().out)
    assert status["campaign"] == "cli" and status["done"] == 12 and status["remaining"] == 0
    assert status["axes"] == ["task"] and len(status["cells"]) == 4
    assert {c["label"] for c in status["cells"]} == {"view", "prior"}

    assert main(["campaign", "status", "--db", str(db)]) == 0
    assert "cli: 12 done, 0 failed, 0 remaining of 12" in capsys.readouterr().out

    out = tmp_path / "trials.csv"
    assert main(["campaign", "export", "--db", str(db), "--out", str(out)]) == 0
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 12 and rows[0]["campaign"] == "cli" and {r["axis_task"] for r in rows} == {"pick", "push"}

    import pyarrow.parquet as pq

    parquet = tmp_path / "rollouts.parquet"
    assert main(["campaign", "export", "--db", str(db), "--out", str(parquet), "--table", "rollouts"]) == 0
    table = pq.read_table(parquet)
    assert table.num_rows > 12 and "score" in table.column_names


@pytest.mark.slow
def test_report_command(spec_path, tmp_path, capsys):
    db = tmp_path / "results.db"
    assert run(spec_path, db, "--no-progress") == 0
    report = tmp_path / "report"
    assert main(["report", "--db", str(db), "--out", str(report)]) == 0
    assert "report.md" in capsys.readouterr().err
    assert (report / "report.md").exists() and (report / "report.html").exists()
    assert (report / "cli-summary.png").exists() and (report / "cli-learning.pdf").exists()


def test_run_with_the_progress_bar_and_a_trials_override(spec_path, tmp_path, capsys):
    db = tmp_path / "results.db"
    assert run(spec_path, db, "--trials", "1") == 0
    err = capsys.readouterr().err
    assert "4 done" in err and "main" in err
    assert run(spec_path, db, "--no-progress") == 2  # growing the campaign is explicit
    assert "pass --extend" in capsys.readouterr().err
    assert run(spec_path, db, "--no-progress", "--extend") == 0
    err = capsys.readouterr().err
    assert "8 done, 0 failed, 4 already in the database" in err and "extended: campaign.trials 1 -> 3" in err


def test_a_bad_spec_is_rejected_before_anything_runs(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(SPEC.replace('explorer = "prior"', 'explorer = "prior"\nbudjet = 3'))
    assert run(path, tmp_path / "r.db") == 2
    err = capsys.readouterr().err
    assert f"{path}: variants.prior.budjet: unknown key" in err
    assert not (tmp_path / "r.db").exists()


def test_an_unknown_plugin_is_reported_with_the_available_ones(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(SPEC.replace('explorer = "prior"', 'explorer = "priors"'))
    assert run(path, tmp_path / "r.db") == 2
    err = capsys.readouterr().err
    assert "variants.prior.explorer: unknown explorer 'priors'; available:" in err and "unified-bo" in err


FAKE_SPEC = f"""
[campaign]
name = "fakes"
trials = 2

[base]
{FAKE_PLUGINS_TOML}{{base}}

[axes]
task = ["pick", "push"]

[variants.v]
{{variant}}
"""


@pytest.fixture
def fake_plugins(tmp_path, monkeypatch):
    """The fake plugins installed as a distribution, as the CLI's own Registry() finds third-party plugins."""
    monkeypatch.syspath_prepend(str(write_distribution(tmp_path / "dist")))


def test_a_spec_of_the_fake_plugins_runs(fake_plugins, tmp_path, capsys):
    path = tmp_path / "fakes.toml"
    path.write_text(FAKE_SPEC.format(base="", variant="explorer_params = { patience = 2, sleep_s = 0.0 }"))
    assert run(path, tmp_path / "r.db", "--no-progress") == 0
    assert "4 done, 0 failed" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("base", "variant", "where"),
    [
        ("", 'robot_params = { chain = "yes" }', "variants.v.robot_params: robot 'fake-world'.chain"),
        ("compressor_params = { stride_samples = 0 }", "", "base.compressor_params: compressor 'keep-every-k'.stride"),
        ("", "explorer_params = { patience = 0 }", "variants.v.explorer_params: explorer 'fake'.patience"),
        (
            "",
            "explorer_params = { sampler_params = { temperature = -1.0 } }",
            "variants.v.explorer_params.sampler: sampler 'fake'.temperature",
        ),
        ("", 'residual = "fake"\nresidual_path = "/nonexistent/r.json"', "variants.v.residual_path: no such model"),
    ],
    ids=["robot", "compressor", "explorer", "sampler", "residual"],
)
def test_a_bad_plugin_value_is_rejected_before_the_first_trial(fake_plugins, tmp_path, capsys, base, variant, where):
    path = tmp_path / "bad.toml"
    path.write_text(FAKE_SPEC.format(base=base, variant=variant))
    db = tmp_path / "r.db"
    assert run(path, db) == 2
    assert f"{path}: {where}" in capsys.readouterr().err
    assert not db.exists()  # nothing ran: the database is created by the first stage


def test_the_residual_stage_parameters_are_checked_before_training(fake_plugins, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    tail = '\n[residual]\nplugin = "fake"\nparams = { scale = 0.0 }\ntrain_variant = "v"\n'
    path.write_text(FAKE_SPEC.format(base="", variant="") + tail)
    assert run(path, tmp_path / "r.db") == 2
    assert f"{path}: residual.params: residual 'fake'.scale" in capsys.readouterr().err
    assert not (tmp_path / "r.db").exists()


def test_bad_arguments(spec_path, tmp_path, capsys):
    assert run(spec_path, tmp_path / "r.db", "--address", "auto") == 2
    assert "--address needs --backend ray" in capsys.readouterr().err
    assert main(["campaign", "status", "--db", str(tmp_path / "none.db")]) == 2
    assert "no such results database" in capsys.readouterr().err
    assert main(["campaign", "export", "--db", str(tmp_path / "none.db"), "--out", str(tmp_path / "x.xlsx")]) == 2
    assert "expected a .csv or .parquet" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["campaign", "run", str(spec_path), "--workers", "0"])
    capsys.readouterr()


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [
        ("--workers", "100000", "expected at most 4096, got 100000"),
        ("--workers", "1e3", "expected a positive integer, got '1e3'"),
        ("--num-cpus", "true", "expected a positive integer, got 'true'"),
        ("--trials", "5.0", "expected a positive integer, got '5.0'"),
    ],
)
def test_run_arguments_are_strict_and_bounded(spec_path, tmp_path, capsys, flag, value, message):
    with pytest.raises(SystemExit) as info:
        main(["campaign", "run", str(spec_path), "--db", str(tmp_path / "r.db"), flag, value])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {flag}" in err and message in err and "Traceback" not in err
    assert not (tmp_path / "r.db").exists()


def test_progress_displays_follow_the_state(capsys):
    from view_core.campaign import ProgressState, RichProgress
    from view_core.campaign.driver import LineProgress

    state = ProgressState(stage="main", total=10, skipped=2)
    with RichProgress() as bar:
        bar(state)
        state.done, state.failed, state.running = 5, 1, 2
        bar(state)
        task = bar._progress.tasks[0]
        assert (task.total, task.completed, task.fields["failed"], task.fields["running"]) == (8, 6, 1, 2)
    lines = LineProgress(every_s=3600)
    lines(ProgressState(stage="main", total=4))
    lines(ProgressState(stage="main", total=4, done=1, running=1))  # within every_s: not printed
    lines(ProgressState(stage="main", total=4, done=3, failed=1))
    err = capsys.readouterr().err
    assert "main: 0/4 (0 done" in err and "main: 4/4 (3 done, 1 failed, 0 running" in err and "1/4" not in err
