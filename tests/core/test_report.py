import json
import math

import numpy as np
import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL, fake_registry, trial_row
from matplotlib.backends.backend_agg import FigureCanvasAgg

from view_core.campaign import SerialBackend, parse_spec, run_campaign
from view_core.campaign.rows import RolloutRow
from view_core.errors import ConfigError
from view_core.report import learning_curve, load_campaigns, mean_sem, percent_change, summarize, wilson, write_report
from view_core.report.document import build_blocks, render_html, render_markdown

NOISE = """
[campaign]
name = "noisy"
description = "a noise sweep"
seed = 5
trials = 4
retries = 0

[axes]
task = ["pick", "move"]
noise_std_m = [0.05, 0.25]

[variants.view]
explorer = "view"
label = "VIEW"

[variants.broken]
explorer = "view"
explorer_params = { behaviour = "raise" }

[report]
x = "noise_std_m"
"""

RESIDUAL = """
[campaign]
name = "resid"
seed = 6
trials = 4

[base]
noise_model = "tanh"

[axes]
task = ["pick", "push"]

[residual]
plugin = "fake"
train_trials = 4
train_variant = "view"

[variants.view]
label = "VIEW"

[variants.view-residual]
use_residual = true
label = "VIEW + residual"

[report]
compare = ["view", "view-residual"]
"""


def test_wilson_interval_matches_published_values():
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    assert wilson(10, 10)[1] == pytest.approx(1.0) and wilson(10, 10)[0] == pytest.approx(0.7225, abs=1e-4)
    assert wilson(0, 0) == (0.0, 1.0)


def test_mean_sem_and_percent_change():
    m, s = mean_sem([1, 2, 3, 4])
    assert m == 2.5 and s == pytest.approx(np.std([1, 2, 3, 4], ddof=1) / 2)
    assert math.isnan(mean_sem([])[0]) and math.isnan(mean_sem([3])[1])
    assert percent_change(10, 6) == pytest.approx(-40.0)
    assert math.isnan(percent_change(0, 6))


def test_learning_curve_holds_a_finished_trials_best_value():
    x, mean, sem = learning_curve([[-5, -3, -4], [-4]])
    np.testing.assert_array_equal(x, [1, 2, 3])
    np.testing.assert_allclose(mean, [-4.5, -3.5, -3.5])
    np.testing.assert_allclose(sem, [0.5, 0.5, 0.5])
    assert learning_curve([])[0].size == 0


def test_a_rollouts_score_is_what_the_learn_loop_recorded():
    from view_core.report.figures import rollout_score

    row = RolloutRow(
        campaign="c",
        key="main/v/-/0000",
        stage="main",
        variant="v",
        task="pick",
        noise_std_m=0.1,
        cell_json="{}",
        seed=0,
        idx=0,
        subtask=0,
        phase="grasp",
        score=-6.0,
        rewards_json="[-0.0, -4.0, -8.0]",
        positions_json="[]",
        holding_grasp=1,
        physics_success=0,
        object_lost=0,
        sim_steps=10,
        wall_s=0.01,
    )
    assert rollout_score(row) == -6.0


def test_summaries_count_errored_trials_as_unsolved():
    def row(key, status, success, rollouts):
        return trial_row(
            key=key, status=status, success=success, rollouts=rollouts, grasp_rollouts=1, task_rollouts=1, wall_s=2.0
        )

    (s,) = summarize([row("a", "done", 1, 10), row("b", "done", 0, 100), row("c", "failed", None, None)])
    assert (s.trials, s.successes, s.errors) == (3, 1, 1)
    assert s.rate == pytest.approx(1 / 3) and (s.rate_lo, s.rate_hi) == pytest.approx(wilson(1, 3))
    assert s.rollouts_mean == 55.0 and s.solved_rollouts_mean == 10.0 and s.wall_total_s == 4.0


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = tmp_path_factory.mktemp("report") / "results.db"
    backend = SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT)
    run_campaign(parse_spec(NOISE), backend=backend, db_path=path)
    run_campaign(
        parse_spec(RESIDUAL),
        backend=SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT),
        db_path=path,
        registry=fake_registry(),
    )
    return path


def test_report_tables_in_markdown_and_html(db, tmp_path):
    datas = load_campaigns(db)
    blocks = build_blocks(datas, {}, db_path=db, out=tmp_path)
    md = render_markdown(blocks)
    assert "## Campaign `noisy`" in md and "## Campaign `resid`" in md
    assert "success rate [95% CI]" in md and "rollouts (solved)" in md and "wall s / trial" in md
    assert "| VIEW | pick | 0.05 | 4 |" in md
    # the broken arm errored on every trial: 0% with its Wilson interval, and its errors listed
    assert "| broken | pick | 0.05 | 4 | 0 | 0% [0, 49] |" in md
    assert "### Errored trials" in md and "RuntimeError: fake trial" in md
    assert "### Change in rollouts" in md and "### Residual training stage" in md
    assert "Artifact `residual`" in md and "[campaign]" in md and "## Environment (latest run)" in md
    page = render_html(blocks)
    assert page.startswith("<!DOCTYPE html>") and page.count("<table>") >= 6
    assert "<code>noisy</code>" in page and "&lt;" not in md


@pytest.mark.slow
def test_report_figures_and_files(db, tmp_path):
    files = write_report(db, tmp_path / "out")
    assert set(files.figures) == {"noisy", "resid"}
    assert set(files.figures["noisy"]) == {"summary", "learning"}
    assert set(files.figures["resid"]) == {"summary", "change", "learning"}
    for path in files.all():
        assert path.exists() and path.stat().st_size > 0
        if path.suffix == ".png":
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        if path.suffix == ".pdf":
            assert path.read_bytes()[:5] == b"%PDF-"
    md = files.markdown.read_text()
    assert "![noisy-summary.png](noisy-summary.png)" in md and "([PDF](resid-change.pdf))" in md
    assert "<img src='resid-change.png'" in files.html.read_text()


def test_the_residual_change_is_the_percentage_decrease(db):
    (data,) = load_campaigns(db, campaign="resid")
    main = {(s.variant, s.cell["task"]): s for s in data.main()}
    for task in ("pick", "push"):
        base, treat = main[("view", task)], main[("view-residual", task)]
        change = percent_change(base.rollouts_mean, treat.rollouts_mean)
        assert -60 < change < -40  # the fake halves the rollouts (integer division)
    assert json.loads(data.artifacts[0].meta_json)["plugin"] == "fake"


def test_one_campaign_only_and_unknown_names(db, tmp_path):
    (data,) = load_campaigns(db, campaign="resid")
    assert data.name == "resid" and data.expected == {"main": 16, "train": 4}
    with pytest.raises(ConfigError, match="no campaign 'nope'; it holds noisy, resid"):
        write_report(db, tmp_path / "x", campaign="nope")


ABLATION = """
[campaign]
name = "ablation"
seed = 7
trials = 2
retries = 0

[axes]
task = ["pick"]
noise_std_m = [0.05, 0.25]

[report]
x = "noise_std_m"
facet = "task"
""" + "".join(f'\n[variants.v{i}]\nexplorer = "view"\nlabel = "arm {i}"\n' for i in range(9))


def test_more_series_than_colours_get_a_row_each(db, tmp_path):
    from view_core.report.figures import PALETTE, draw_figures, summary_layout

    path = tmp_path / "ablation.db"
    run_campaign(
        parse_spec(ABLATION), backend=SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT), db_path=path
    )
    (many,) = load_campaigns(path)
    assert len({s.variant for s in many.main()}) > len(PALETTE)
    layouts = {d.name: summary_layout(d) for d in load_campaigns(db)}
    assert layouts == {"noisy": "lines", "resid": "bars"} and summary_layout(many) == "rows"
    (png, pdf) = draw_figures(many, tmp_path / "out")["summary"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and pdf.read_bytes()[:5] == b"%PDF-"


def test_paired_differences_against_the_first_variant(db, tmp_path):
    from view_core.report.paired import paired_differences

    (noisy,) = load_campaigns(db, campaign="noisy")
    rows = paired_differences(noisy)
    assert [(r.variant, r.group, r.pairs) for r in rows] == [
        ("broken", "noise_std_m=0.05", 8),
        ("broken", "noise_std_m=0.25", 8),
    ]
    for r in rows:  # every "broken" trial errored: unsolved, and no rollouts to pair
        view = [t for t in noisy.trials if t.variant == "view" and f"noise_std_m={t.cell['noise_std_m']:g}" == r.group]
        assert r.success_pp.value == pytest.approx(-100 * sum(t.success for t in view) / len(view))
        assert not r.rollouts.defined
    # arms that are the same config give the same trials: every difference is exactly zero
    path = tmp_path / "same.db"
    run_campaign(
        parse_spec(ABLATION), backend=SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT), db_path=path
    )
    (same,) = load_campaigns(path)
    rows = paired_differences(same)
    assert len(rows) == 8 * 2 and all(r.pairs == 2 for r in rows)
    assert all((r.success_pp.lo, r.success_pp.hi, r.rollouts.lo, r.rollouts.hi) == (0, 0, 0, 0) for r in rows)
    md = write_report(path, tmp_path / "out").markdown.read_text()
    assert "### Against arm 0, trial by trial" in md and "| arm 8 | noise_std_m=0.25 | 2 | +0.0 pp [+0.0, +0.0] |" in md


def test_a_study_with_several_residual_fits_reports_each_fit(tmp_path):
    text = RESIDUAL.replace('train_variant = "view"', 'train_variant = "view"\nfits = 2')
    db = tmp_path / "r.db"
    run_campaign(
        parse_spec(text),
        backend=SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT),
        db_path=db,
        registry=fake_registry(),
    )
    (data,) = load_campaigns(db)
    md = render_markdown(build_blocks([data], {}, db_path=db, out=tmp_path))
    section = md.split("### Residual fits", 1)[1].split("###", 1)[0]
    table = [line for line in section.splitlines() if line.startswith("| ") and "---" not in line]
    header, *fits = table
    assert "solved / training trials" in header and "rollouts: VIEW + residual" in header and "vs VIEW" in header
    assert [row.split("|")[1].strip() for row in fits] == ["0", "1"]
    # each fit was used by the evaluation trials of every other index: 2 of 4 per task, 2 tasks
    assert all(row.split("|")[6].strip() == "4" for row in fits)
    assert all(row.split("|")[8].strip().endswith("%") for row in fits)


CROWDED = """
[campaign]
name = "crowded"
seed = 8
trials = 1
retries = 0

[axes]
task = ["pick", "push", "move"]
noise_std_m = [0.05, 0.25]

[report]
x = "noise_std_m"
facet = "task"
title = "A long title: the extracted prior against the recording's truth, with distractors"
""" + "".join(
    f'\n[variants.v{i}]\nexplorer = "view"\nlabel = "arm {i}, a label as long as a video study\'s arm names"\n'
    for i in range(8)
)


def test_no_legend_covers_a_figures_title(tmp_path, monkeypatch):
    import view_core.report.figures as figures

    drawn = []
    save = figures._save

    def keep(fig, out, stem):
        paths = save(fig, out, stem)
        drawn.append((stem, fig))
        return paths

    monkeypatch.setattr(figures, "_save", keep)
    path = tmp_path / "crowded.db"
    run_campaign(
        parse_spec(CROWDED), backend=SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT), db_path=path
    )
    (data,) = load_campaigns(path)
    assert figures.summary_layout(data) == "lines"
    figures.draw_figures(data, tmp_path / "out")
    assert {stem for stem, _ in drawn} == {"crowded-summary", "crowded-learning"}
    for stem, fig in drawn:
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        renderer = canvas.get_renderer()
        (title,) = [t.get_window_extent(renderer) for t in fig.texts if t.get_text() == fig.get_suptitle()]
        assert fig.legends, stem
        for legend in fig.legends:
            assert len(legend.get_texts()) >= 8, stem
            assert not title.overlaps(legend.get_window_extent(renderer)), f"{stem}: the legend covers the title"
        if stem == "crowded-learning":  # 16 series, more than the palette's colours: still no two lines alike
            looks = [(line.get_color(), line.get_linestyle()) for line in fig.axes[0].get_lines()]
            assert len(looks) == 16 and len(set(looks)) == 16
