from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL, trial_row

from view_core.campaign import SerialBackend, parse_spec, run_campaign
from view_core.campaign.rows import TrialRow
from view_core.report import claims_markdown, load_campaigns
from view_core.report.claims import (
    CLAIMS,
    HEADERS,
    bootstrap_mean,
    bootstrap_percent_change,
    claim_rows,
    main,
    mean_interval,
    newcombe,
    welch,
)
from view_core.report.document import build_blocks, render_markdown
from view_core.report.stats import Z95


@dataclass(frozen=True)
class Camp:
    """What the claims read of a campaign: its name and trial rows."""

    name: str
    trials: list[TrialRow]


def rows(
    variant: str,
    *,
    n: int = 50,
    solved: int | None = None,
    rollouts: Sequence[int] | int = 5,
    task: str = "pick",
    sigma: float = 0.15,
    stage: str = "main",
    errored: int = 0,
) -> list[TrialRow]:
    """``n`` trials of one cell: the first ``solved`` succeed (all by default), the last ``errored`` errored out;
    ``rollouts`` cycles over the trials that ran.
    """
    solved = n if solved is None else solved
    counts = [rollouts] if isinstance(rollouts, int) else list(rollouts)
    out = []
    for i in range(n):
        ran = i < n - errored
        out.append(
            trial_row(
                key=f"{stage}/{variant}/{task}/{sigma}/{i:04d}",
                stage=stage,
                variant=variant,
                task=task,
                noise_std_m=sigma,
                cell_json=json.dumps({"task": task, "noise_std_m": sigma}),
                status="done" if ran else "failed",
                success=(1 if i < solved else 0) if ran else None,
                rollouts=counts[i % len(counts)] if ran else None,
            )
        )
    return out


def result(campaigns: list[Camp], index: int) -> tuple[str, str]:
    """(paper arm's verdict, viewil's verdict) of claim ``index`` (0-based, ``CLAIMS`` order)."""
    row = claim_rows(campaigns)[index]
    return row.arms[0].verdict, row.arms[1].verdict


SPREAD = [4, 6]  # rollouts with a little spread (mean 5 over 50 trials), so Welch intervals are finite and narrow


# intervals ------------------------------------------------------------------------------------------------------------
def test_newcombe_matches_the_published_example():
    # Newcombe (1998), Statistics in Medicine 17:873, example (a): 56/70 vs 48/80 -> 0.2000 [0.0524, 0.3339]
    d = newcombe(56, 70, 48, 80)
    assert d.value == pytest.approx(0.2)
    assert d.lo == pytest.approx(0.0524, abs=1e-4) and d.hi == pytest.approx(0.3339, abs=1e-4)
    assert not newcombe(1, 0, 1, 2).defined


def test_welch_and_mean_interval_by_hand():
    # means 2.5 and 4; variances 5/3 and 4 -> se = sqrt(5/12 + 4/3) = sqrt(1.75)
    d = welch([1, 2, 3, 4], [2, 4, 6])
    half = Z95 * math.sqrt(1.75)
    assert (d.value, d.lo, d.hi) == pytest.approx((-1.5, -1.5 - half, -1.5 + half))
    assert not welch([1], [2, 3]).defined
    m = mean_interval([1, 2, 3, 4])  # SEM = sqrt(5/3) / 2
    assert (m.value, m.lo, m.hi) == pytest.approx(
        (2.5, 2.5 - Z95 * math.sqrt(5 / 3) / 2, 2.5 + Z95 * math.sqrt(5 / 3) / 2)
    )
    assert not mean_interval([3]).defined


def test_bootstrap_is_seeded_and_brackets_the_estimate():
    rng = np.random.default_rng(1)
    base, treat = rng.poisson(20, 60).tolist(), rng.poisson(10, 60).tolist()
    a, b = bootstrap_percent_change(base, treat), bootstrap_percent_change(base, treat)
    assert (a.value, a.lo, a.hi) == (b.value, b.lo, b.hi)  # same seed -> bit-identical
    assert a.lo < a.value < a.hi and a.value == pytest.approx(100 * (np.mean(treat) - np.mean(base)) / np.mean(base))
    c = bootstrap_percent_change([10, 10], [5, 5])  # no spread: the interval collapses onto the estimate
    assert (c.value, c.lo, c.hi) == (-50.0, -50.0, -50.0)
    assert not bootstrap_percent_change([], [1]).defined


def test_a_bootstrap_by_group_holds_the_spread_between_groups():
    rng = np.random.default_rng(2)
    base = rng.poisson(20, 50).tolist()
    # five residual fits, 10 trials each: two fits save a lot, three little; within a fit trials agree closely
    means = [8, 9, 17, 18, 19]
    treat = [float(m + rng.integers(-1, 2)) for m in means for _ in range(10)]
    groups = [f"fit{k}" for k in range(5) for _ in range(10)]
    flat = bootstrap_percent_change(base, treat)
    grouped = bootstrap_percent_change(base, treat, treatment_groups=groups)
    assert grouped.value == flat.value
    assert grouped.hi - grouped.lo > 1.5 * (flat.hi - flat.lo)  # trials treated as independent understate it
    assert grouped.lo < grouped.value < grouped.hi
    same = bootstrap_percent_change(base, treat, treatment_groups=groups)
    assert (same.lo, same.hi) == (grouped.lo, grouped.hi)
    # one label is no grouping: the plain bootstrap, bit for bit
    one = bootstrap_percent_change(base, treat, treatment_groups=["fit0"] * 50)
    assert (one.value, one.lo, one.hi) == (flat.value, flat.lo, flat.hi)
    with pytest.raises(ValueError, match="treatment_groups: expected 50 labels, got 3"):
        bootstrap_percent_change(base, treat, treatment_groups=["a", "b", "c"])
    level = bootstrap_mean(treat, groups)
    assert level.value == pytest.approx(np.mean(treat)) and level.hi - level.lo > 2 * 1.96 * (
        np.std(treat, ddof=1) / np.sqrt(50)
    )


# noise claims ---------------------------------------------------------------------------------------------------------
def noise(
    *, move_solved: int = 50, drop_solved: int = 30, low_rollouts: Sequence[int] = SPREAD, move_extra: int = 0
) -> Camp:
    """The paper arm ``view`` on the noise sweep (no viewil arm): every task at 0.05-0.20 m, 50 trials per cell."""
    trials: list[TrialRow] = []
    for task in ("pick", "push", "move"):
        extra = move_extra if task == "move" else 0
        for sigma in (0.05, 0.10, 0.15):
            solved = move_solved if task == "move" else 50
            counts = low_rollouts if sigma == 0.05 else SPREAD
            trials += rows("view", task=task, sigma=sigma, solved=solved, rollouts=[r + extra for r in counts])
        trials += rows("view", task=task, sigma=0.20, solved=drop_solved, rollouts=[r + 10 for r in SPREAD])
    return Camp("noise", trials)


def test_noise_plateau_needs_every_tasks_lower_bound_at_90_percent():
    assert result([noise()], 0) == ("reproduced", "not measured")
    # move at 45/50 in each cell: 135/150 pooled, Wilson lower bound 0.84 < 0.90
    assert result([noise(move_solved=45)], 0)[0] == "not reproduced"
    text = claim_rows([noise(move_solved=45)])[0].arms[0].text
    assert text.startswith("97% [95, 98]") and "lowest cell: move at 0.05 m, 90% [79, 96]" in text


def test_noise_drop_at_020():
    assert result([noise(drop_solved=30)], 1)[0] == "reproduced"
    assert result([noise(drop_solved=49)], 1)[0] == "not reproduced"


def test_noise_rollouts_rise_from_the_smallest_to_the_largest_sigma():
    assert result([noise()], 2)[0] == "reproduced"
    # the smallest sigma as costly as the largest: no rise
    assert result([noise(low_rollouts=[r + 10 for r in SPREAD])], 2)[0] == "not reproduced"


def test_move_needs_more_rollouts():
    assert result([noise(move_extra=3)], 3)[0] == "reproduced"
    assert result([noise()], 3)[0] == "not reproduced"


def test_errored_and_training_trials():
    # errored trials are unsolved (45 ran and solved of 50 at every cell: lower bound < 90%), and their (missing)
    # rollouts do not enter means; training-stage trials are ignored
    camp = Camp("noise", [t for task in ("pick", "push", "move") for t in rows("view", task=task, errored=5)])
    assert result([camp], 0)[0] == "not reproduced"
    camp = Camp("noise", noise().trials + rows("view", stage="train", solved=0, task="move"))
    assert result([camp], 0)[0] == "reproduced"


# compression claims ---------------------------------------------------------------------------------------------------
def compression(squishe: int = 5, rates: dict[int, tuple[int, int]] | None = None, arm: str = "view") -> Camp:
    """squishe at ``squishe`` mean rollouts (all solved); each rate (hz -> (mean rollouts, solved of 50))."""
    rates = rates or {5: (10, 50), 10: (12, 50), 20: (15, 50)}
    trials = rows(f"squishe-{arm}", rollouts=[r + squishe - 5 for r in SPREAD])
    for hz, (mean, solved) in rates.items():
        trials += rows(f"uniform-{hz}hz-{arm}", rollouts=[r + mean - 5 for r in SPREAD], solved=solved)
    return Camp("compression", trials)


def test_squishe_beats_every_rate():
    assert result([compression()], 4) == ("reproduced", "not measured")
    # better on success at 5 Hz (same rollouts) still counts
    assert result([compression(rates={5: (5, 30), 10: (12, 50), 20: (15, 50)})], 4)[0] == "reproduced"
    # no better than 10 Hz on either measure
    assert result([compression(rates={5: (10, 50), 10: (5, 50), 20: (15, 50)})], 4)[0] == "not reproduced"
    # better on rollouts but worse on success against 20 Hz: "worse on neither" fails
    camp = compression()
    camp = Camp(
        "compression", [t for t in camp.trials if t.variant != "squishe-view"] + rows("squishe-view", solved=25)
    )
    assert result([camp], 4)[0] == "not reproduced"
    # a rate missing: not measured
    assert result([compression(rates={5: (10, 50), 10: (12, 50)})], 4)[0] == "not measured"


def test_more_waypoints_cost_more_rollouts():
    assert result([compression()], 5)[0] == "reproduced"
    assert result([compression(rates={5: (15, 50), 10: (12, 50), 20: (10, 50)})], 5)[0] == "not reproduced"
    both = Camp("compression", compression().trials + compression(arm="viewil").trials)
    assert result([both], 5) == ("reproduced", "reproduced")


# exploration claims ---------------------------------------------------------------------------------------------------
def exploration(
    *, ours: tuple[int, int] = (5, 48), unified: tuple[int, int] = (10, 30), uniform_sampler: int = 8
) -> Camp:
    """view, unified-bo, uniform-sampler: (mean rollouts, solved of 50) or mean rollouts."""
    return Camp(
        "exploration",
        rows("view", rollouts=[r + ours[0] - 5 for r in SPREAD], solved=ours[1])
        + rows("unified-bo", rollouts=[r + unified[0] - 5 for r in SPREAD], solved=unified[1])
        + rows("uniform-sampler", rollouts=[r + uniform_sampler - 5 for r in SPREAD]),
    )


def test_split_beats_unified_bo():
    assert result([exploration()], 6) == ("reproduced", "not measured")
    assert result([exploration(unified=(10, 48))], 6)[0] == "not reproduced"  # success not separated
    assert result([exploration(unified=(5, 30))], 6)[0] == "not reproduced"  # rollouts not separated


def test_qd_sampler_against_the_uniform_sampler():
    row = claim_rows([exploration(uniform_sampler=8)])[7]
    assert row.arms[0].verdict == "reproduced" and row.cells()[-1].startswith(
        "paper arm: reproduced (separated: QD fewer rollouts)"
    )
    row = claim_rows([exploration(uniform_sampler=2)])[7]
    assert row.arms[0].summary == "not reproduced (separated: uniform fewer rollouts)"
    row = claim_rows([exploration(uniform_sampler=5)])[7]
    assert row.arms[0].summary == "not reproduced (not shown to differ)"


# residual claims ------------------------------------------------------------------------------------------------------
def residual(without: int = 20, with_residual: int = 8, name: str = "residual", arm: str = "view") -> Camp:
    return Camp(
        name,
        rows(arm, rollouts=[r + without - 5 for r in SPREAD], task="move")
        + rows(f"{arm}-residual", rollouts=[r + with_residual - 5 for r in SPREAD], task="push")
        + rows(arm, stage="train", rollouts=100),
    )


def fitted(camp: Camp, fits: int) -> Camp:
    """The campaign with its residual variant's trials spread over ``fits`` models, trial i on model i % fits."""
    out, i = [], 0
    for t in camp.trials:
        if t.variant.endswith("-residual"):
            path = f"residual/sha256-{i % fits}.model"
            t = dataclasses.replace(t, trial_index=i, config_json=json.dumps({"residual_path": path}))
            i += 1
        out.append(t)
    return Camp(camp.name, out)


def test_residual_saves_more_than_40_percent():
    assert result([residual(20, 8)], 8) == ("reproduced", "not measured")  # -60%
    assert claim_rows([residual(20, 8)])[8].arms[0].note == "one residual fit"
    many = claim_rows([fitted(residual(20, 8), 5)])[8].arms[0]
    assert many.verdict == "reproduced" and many.note == "5 residual fits, resampled by fit"
    assert result([residual(20, 15)], 8)[0] == "not reproduced"  # -25%
    text = claim_rows([residual(20, 10)])[8].arms[0].text
    assert text.startswith("-50.0% [") and "(10.0 vs 20.0 rollouts)" in text


def test_residual_needs_fewer_than_10_rollouts():
    assert result([residual(20, 5)], 9)[0] == "reproduced"
    assert result([residual(20, 12)], 9)[0] == "not reproduced"
    # viewil's arm lives in its own campaign, with its own variant names
    viewil = residual(20, 5, name="residual-viewil", arm="viewil")
    viewil = Camp(viewil.name, [t for t in viewil.trials if t.variant != "viewil-residual"])
    viewil = Camp(viewil.name, viewil.trials + rows("viewil-residual", rollouts=[11, 13]))
    assert result([residual(20, 5), viewil], 9) == ("reproduced", "not reproduced")


# the table ------------------------------------------------------------------------------------------------------------
def test_absent_campaigns_and_variants_are_not_measured():
    for row in claim_rows([]):
        assert [a.verdict for a in row.arms] == ["not measured", "not measured"]
        assert row.cells()[-1] == "paper arm: not measured; viewil: not measured"
    assert claim_rows([])[0].arms[0].text == "- (no campaign `noise`)"
    row = claim_rows([Camp("noise", rows("viewil", sigma=0.05))])[0]
    assert row.arms[0].text == "- (no `view` trials in `noise`)" and row.arms[0].verdict == "not measured"
    assert row.arms[1].text.startswith("100% [")  # 50/50: one task only, but measured


def test_every_claim_states_its_rule_and_the_papers_figure():
    md = claims_markdown([noise()])
    lines = md.strip().splitlines()
    assert lines[0] == "| " + " | ".join(HEADERS) + " |" and len(lines) == 2 + len(CLAIMS)
    for claim, line in zip(CLAIMS, lines[2:], strict=True):
        assert line.startswith(f"| {claim.campaign}: {claim.text} (rule: ") and f"| {claim.paper} |" in line


QUICK = """
[campaign]
name = "quick"
seed = 1
trials = 2
retries = 0

[axes]
task = ["pick"]
noise_std_m = [0.05, 0.15]

[variants.view]
explorer = "view"
"""


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = tmp_path_factory.mktemp("claims") / "results.db"
    noise_spec = QUICK.replace('"quick"', '"noise"').replace("[0.05, 0.15]", "[0.15, 0.20]")
    noise_spec += '\n[variants.viewil]\nexplorer = "view"\n'
    for text in (QUICK, noise_spec):
        run_campaign(
            parse_spec(text), backend=SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT), db_path=path
        )
    return path


def test_the_report_leads_with_the_claims_only_for_paper_campaigns(db, tmp_path):
    quick = load_campaigns(db, campaign="quick")
    blocks = build_blocks(quick, {}, db_path=db, out=tmp_path)
    assert "Paper claims" not in render_markdown(blocks)
    assert blocks[2].kind == "h2" and blocks[2].text == "Campaign `quick`"

    blocks = build_blocks(load_campaigns(db), {}, db_path=db, out=tmp_path)
    assert [b.kind for b in blocks[:4]] == ["h1", "p", "h2", "table"] and blocks[2].text == "Paper claims"
    table = blocks[3]
    assert table.headers == HEADERS and len(table.rows) == len(CLAIMS)
    # noise measured (two trials per cell: intervals exist), the other studies absent
    assert "not measured" not in table.rows[1][-1]
    assert table.rows[4][-1] == "paper arm: not measured; viewil: not measured"
    md = render_markdown(blocks)
    assert md.index("## Paper claims") < md.index("## Campaign `quick`") < md.index("## Campaign `noise`")


def test_the_module_prints_the_markdown_table(db, capsys):
    assert main([str(db)]) == 0
    out = capsys.readouterr().out
    assert out == claims_markdown(load_campaigns(db, rollouts=False)) and out.startswith("| claim | paper |")
    assert main([]) == 2 and "usage" in capsys.readouterr().err
    assert main([str(db) + ".missing"]) == 1 and "no such results database" in capsys.readouterr().err
