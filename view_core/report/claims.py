"""The paper's claims, each checked on the paper-study campaigns by a rule fixed here before any result is read.

- ``claim_rows(campaigns)`` -> one ``ClaimRow`` per claim: each arm's measured value with its 95% interval and verdict.
- ``claims_table(campaigns)`` -> (headers, rows) for the report; ``claims_markdown(campaigns)`` the same as Markdown.
- ``newcombe``, ``welch``, ``mean_interval``, ``bootstrap_percent_change``: the 95% intervals the rules use.
- ``python -m view_core.report.claims DB`` prints the Markdown table.

Two arms: the paper's VIEW (variants ``view*``) and viewil's (``viewil*``). Conventions as in ``stats``: main-stage
trials only; an errored trial counts as unsolved; rollout means are over the trials that ran. An arm is "not measured"
when its campaign or variant is absent (or has too few trials for an interval).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from view_core.campaign.grid import MAIN
from view_core.campaign.rows import TrialRow
from view_core.report.stats import Z95, mean_sem, percent_change, wilson

__all__ = [
    "HEADERS",
    "PAPER_CAMPAIGNS",
    "CLAIMS",
    "Arm",
    "ArmResult",
    "Claim",
    "ClaimRow",
    "Interval",
    "bootstrap_mean",
    "bootstrap_percent_change",
    "claim_rows",
    "claims_markdown",
    "claims_table",
    "has_paper_campaigns",
    "mean_interval",
    "newcombe",
    "welch",
]

NOISE, COMPRESSION, EXPLORATION = "noise", "compression", "exploration"
PAPER_CAMPAIGNS = (NOISE, COMPRESSION, EXPLORATION, "residual", "residual-viewil")
HEADERS = ["claim", "paper", "VIEW (paper) arm", "viewil arm", "verdict"]
REPRODUCED, NOT_REPRODUCED, NOT_MEASURED = "reproduced", "not reproduced", "not measured"
#: the paper's low-noise range is sigma 0.05-0.15 m; the tolerance absorbs float noise in stored axis values
LOW_NOISE_M = 0.15 + 1e-9
UNIFORM_RATES_HZ = (5, 10, 20)


class CampaignTrials(Protocol):
    """What the claims read of a campaign (``CampaignData`` has it)."""

    @property
    def name(self) -> str: ...

    @property
    def trials(self) -> Sequence[TrialRow]: ...


@dataclass(frozen=True, kw_only=True)
class Interval:
    """An estimate with its 95% interval; NaN where undefined."""

    value: float
    lo: float
    hi: float

    @property
    def defined(self) -> bool:
        return not any(math.isnan(x) for x in (self.value, self.lo, self.hi))


NAN = Interval(value=math.nan, lo=math.nan, hi=math.nan)


# intervals ------------------------------------------------------------------------------------------------------------
def newcombe(k1: int, n1: int, k2: int, n2: int, z: float = Z95) -> Interval:
    """p1 - p2 with Newcombe's hybrid score interval (1998, method 10), built from the two Wilson intervals."""
    if n1 <= 0 or n2 <= 0:
        return NAN
    p1, p2 = k1 / n1, k2 / n2
    (l1, u1), (l2, u2) = wilson(k1, n1, z), wilson(k2, n2, z)
    d = p1 - p2
    return Interval(value=d, lo=d - math.hypot(p1 - l1, u2 - p2), hi=d + math.hypot(u1 - p1, p2 - l2))


def welch(a: Sequence[float], b: Sequence[float], z: float = Z95) -> Interval:
    """mean(a) - mean(b) with a normal-approximation Welch interval (unequal variances); NaN below two values each."""
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if x.size < 2 or y.size < 2:
        return NAN
    d = float(x.mean() - y.mean())
    se = math.sqrt(x.var(ddof=1) / x.size + y.var(ddof=1) / y.size)
    return Interval(value=d, lo=d - z * se, hi=d + z * se)


def mean_interval(values: Sequence[float], z: float = Z95) -> Interval:
    """The mean with mean +- z SEM; NaN below two values."""
    m, s = mean_sem(values)
    return NAN if math.isnan(s) else Interval(value=m, lo=m - z * s, hi=m + z * s)


def _resample_means(
    values: np.ndarray, groups: np.ndarray | None, resamples: int, rng: np.random.Generator
) -> np.ndarray:
    """(resamples,) bootstrap means of ``values``: drawn with replacement, or with ``groups`` (one label per value,
    two labels or more) in two stages: the groups with replacement, then each drawn group's values within it.
    """
    if groups is None or np.unique(groups).size < 2:
        return values[rng.integers(0, values.size, size=(resamples, values.size))].mean(axis=1)
    members = [values[groups == g] for g in np.unique(groups)]
    out = np.empty(resamples)
    for r in range(resamples):
        drawn = [members[i] for i in rng.integers(0, len(members), size=len(members))]
        out[r] = np.concatenate([m[rng.integers(0, m.size, size=m.size)] for m in drawn]).mean()
    return out


def bootstrap_percent_change(
    baseline: Sequence[float],
    treatment: Sequence[float],
    *,
    treatment_groups: Sequence[str] | None = None,
    resamples: int = 2000,
    seed: int = 0,
) -> Interval:
    """Percent change of the mean (treatment vs baseline) with a percentile-bootstrap 95% interval.

    Each resample draws both groups' values with replacement, within their group, from ``default_rng(seed)``:
    the same inputs give the same interval, bit for bit. ``treatment_groups`` labels each treatment value with what
    it shares with others (a residual study's fit): with two labels or more the treatment is resampled by label
    first, so the interval holds the spread between them.
    """
    b, t = np.asarray(baseline, dtype=np.float64), np.asarray(treatment, dtype=np.float64)
    if b.size == 0 or t.size == 0:
        return NAN
    groups = None if treatment_groups is None else np.asarray(treatment_groups)
    if groups is not None and groups.shape != t.shape:
        raise ValueError(f"treatment_groups: expected {t.size} labels, got {groups.size}")
    value = percent_change(float(b.mean()), float(t.mean()))
    rng = np.random.default_rng(seed)
    mb = _resample_means(b, None, resamples, rng)
    mt = _resample_means(t, groups, resamples, rng)
    with np.errstate(divide="ignore", invalid="ignore"):
        changes = 100.0 * (mt - mb) / mb
    lo, hi = np.percentile(changes, [2.5, 97.5])
    return Interval(value=value, lo=float(lo), hi=float(hi))


def bootstrap_mean(values: Sequence[float], groups: Sequence[str], *, resamples: int = 2000, seed: int = 0) -> Interval:
    """The mean with a percentile-bootstrap 95% interval, resampled by ``groups`` first (``_resample_means``)."""
    v = np.asarray(values, dtype=np.float64)
    if v.size < 2:
        return NAN
    means = _resample_means(v, np.asarray(groups), resamples, np.random.default_rng(seed))
    lo, hi = np.percentile(means, [2.5, 97.5])
    return Interval(value=float(v.mean()), lo=float(lo), hi=float(hi))


# data -----------------------------------------------------------------------------------------------------------------
class _NotMeasured(Exception):
    """An arm's claim cannot be evaluated: what is missing."""


class _Pool:
    """Main-stage trials by (campaign, variant)."""

    def __init__(self, campaigns: Iterable[CampaignTrials]) -> None:
        self._rows: dict[tuple[str, str], list[TrialRow]] = {}
        self._campaigns: set[str] = set()
        for c in campaigns:
            self._campaigns.add(c.name)
            for r in c.trials:
                if r.stage == MAIN:
                    self._rows.setdefault((c.name, r.variant), []).append(r)

    def trials(self, campaign: str, variant: str) -> list[TrialRow]:
        if campaign not in self._campaigns:
            raise _NotMeasured(f"no campaign `{campaign}`")
        rows = self._rows.get((campaign, variant))
        if not rows:
            raise _NotMeasured(f"no `{variant}` trials in `{campaign}`")
        return rows


def _kn(rows: Sequence[TrialRow]) -> tuple[int, int]:
    """(successes, trials): an errored trial is a trial that did not succeed."""
    return sum(1 for r in rows if r.status == "done" and r.success == 1), len(rows)


def _rate(rows: Sequence[TrialRow]) -> Interval:
    k, n = _kn(rows)
    lo, hi = wilson(k, n)
    return Interval(value=k / n, lo=lo, hi=hi) if n else NAN


def _rollouts(rows: Sequence[TrialRow]) -> list[float]:
    """Rollouts of the trials that ran (a failed-to-solve trial counts its whole budget)."""
    return [float(r.rollouts) for r in rows if r.status == "done" and r.rollouts is not None]


def _at(rows: Sequence[TrialRow], sigma_m: float) -> list[TrialRow]:
    return [r for r in rows if math.isclose(r.noise_std_m, sigma_m, abs_tol=1e-9)]


def _low_noise(rows: Sequence[TrialRow]) -> list[TrialRow]:
    return [r for r in rows if r.noise_std_m <= LOW_NOISE_M]


def _need(*intervals: Interval) -> None:
    if not all(iv.defined for iv in intervals):
        raise _NotMeasured("too few trials for an interval")


# formatting -----------------------------------------------------------------------------------------------------------
def _percent(iv: Interval) -> str:
    return f"{100 * iv.value:.0f}% [{100 * iv.lo:.0f}, {100 * iv.hi:.0f}]"


def _points(iv: Interval) -> str:
    return f"{100 * iv.value:+.1f} pp [{100 * iv.lo:.1f}, {100 * iv.hi:.1f}]"


def _diff(iv: Interval) -> str:
    return f"{iv.value:+.1f} [{iv.lo:.1f}, {iv.hi:.1f}]"


def _mean(iv: Interval) -> str:
    return f"{iv.value:.1f} [{iv.lo:.1f}, {iv.hi:.1f}]"


# claims ---------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class Arm:
    """One arm's variant names in every paper-study campaign."""

    label: str
    explorer: str
    uniform_sampler: str
    residual_campaign: str
    residual: str

    def compression(self, compressor: str) -> str:
        return f"{compressor}-{self.explorer}"


ARMS = (
    Arm(
        label="paper arm",
        explorer="view",
        uniform_sampler="uniform-sampler",
        residual_campaign="residual",
        residual="view-residual",
    ),
    Arm(
        label="viewil",
        explorer="viewil",
        uniform_sampler="viewil-uniform-sampler",
        residual_campaign="residual-viewil",
        residual="viewil-residual",
    ),
)


@dataclass(frozen=True, kw_only=True)
class ArmResult:
    """One arm's measured value (cell text) and verdict; ``note`` qualifies the verdict."""

    text: str
    verdict: str
    note: str = ""

    @property
    def summary(self) -> str:
        return f"{self.verdict} ({self.note})" if self.note else self.verdict


def _verdict(ok: bool) -> str:
    return REPRODUCED if ok else NOT_REPRODUCED


@dataclass(frozen=True, kw_only=True)
class Claim:
    """A claim of the paper, the rule that decides it, the paper's figure in words, and its evaluation per arm."""

    campaign: str
    text: str
    rule: str
    paper: str
    evaluate: Callable[[_Pool, Arm], ArmResult]

    @property
    def cell(self) -> str:
        return f"{self.campaign}: {self.text} (rule: {self.rule})"


def _noise_plateau(pool: _Pool, arm: Arm) -> ArmResult:
    rows = _low_noise(pool.trials(NOISE, arm.explorer))
    if not rows:
        raise _NotMeasured("no trial at sigma <= 0.15 m")
    by_cell: dict[tuple[str, float], list[TrialRow]] = {}
    by_task: dict[str, list[TrialRow]] = {}
    for r in rows:
        by_cell.setdefault((r.task, r.noise_std_m), []).append(r)
        by_task.setdefault(r.task, []).append(r)
    cells = {k: _rate(v) for k, v in by_cell.items()}
    (task, sigma), worst = min(cells.items(), key=lambda kv: (kv[1].value, kv[1].lo))
    tasks = {k: _rate(v) for k, v in by_task.items()}
    weakest, bound = min(tasks.items(), key=lambda kv: kv[1].lo)
    text = (
        f"{_percent(_rate(rows))}; lowest cell: {task} at {sigma:g} m, {_percent(worst)}; "
        f"lowest task bound: {weakest} {100 * bound.lo:.1f}%"
    )
    return ArmResult(text=text, verdict=_verdict(all(iv.lo >= 0.90 for iv in tasks.values())))


def _noise_drop(pool: _Pool, arm: Arm) -> ArmResult:
    rows = pool.trials(NOISE, arm.explorer)
    high, low = _at(rows, 0.20), _at(rows, 0.15)
    if not high or not low:
        raise _NotMeasured("needs sigma 0.15 and 0.20 m")
    d = newcombe(*_kn(high), *_kn(low))
    return ArmResult(
        text=f"{_points(d)} ({_percent(_rate(high))} vs {_percent(_rate(low))})", verdict=_verdict(d.hi < 0)
    )


def _noise_rollouts(pool: _Pool, arm: Arm) -> ArmResult:
    rows = pool.trials(NOISE, arm.explorer)
    sigmas = sorted({r.noise_std_m for r in rows})
    if len(sigmas) < 2:
        raise _NotMeasured("needs two noise levels")
    d = welch(_rollouts(_at(rows, sigmas[-1])), _rollouts(_at(rows, sigmas[0])))
    _need(d)
    return ArmResult(text=f"{_diff(d)} ({sigmas[-1]:g} vs {sigmas[0]:g} m)", verdict=_verdict(d.lo > 0))


def _noise_move(pool: _Pool, arm: Arm) -> ArmResult:
    rows = _low_noise(pool.trials(NOISE, arm.explorer))
    move = [r for r in rows if r.task == "move"]
    other = [r for r in rows if r.task in ("pick", "push")]
    d = welch(_rollouts(move), _rollouts(other))
    _need(d)
    return ArmResult(text=_diff(d), verdict=_verdict(d.lo > 0))


def _squishe(pool: _Pool, arm: Arm) -> ArmResult:
    squishe = pool.trials(COMPRESSION, arm.compression("squishe"))
    parts, ok = [], True
    for hz in UNIFORM_RATES_HZ:
        uniform = pool.trials(COMPRESSION, arm.compression(f"uniform-{hz}hz"))
        rollouts = welch(_rollouts(squishe), _rollouts(uniform))
        success = newcombe(*_kn(squishe), *_kn(uniform))
        _need(rollouts, success)
        better = rollouts.hi < 0 or success.lo > 0
        worse = rollouts.lo > 0 or success.hi < 0
        ok = ok and better and not worse
        parts.append(f"{hz} Hz: rollouts {_diff(rollouts)}, success {_points(success)}")
    return ArmResult(text="; ".join(parts), verdict=_verdict(ok))


def _waypoints(pool: _Pool, arm: Arm) -> ArmResult:
    fine = pool.trials(COMPRESSION, arm.compression("uniform-20hz"))
    coarse = pool.trials(COMPRESSION, arm.compression("uniform-5hz"))
    d = welch(_rollouts(fine), _rollouts(coarse))
    _need(d)
    return ArmResult(text=_diff(d), verdict=_verdict(d.lo > 0))


def _split(pool: _Pool, arm: Arm) -> ArmResult:
    ours, unified = pool.trials(EXPLORATION, arm.explorer), pool.trials(EXPLORATION, "unified-bo")
    success = newcombe(*_kn(ours), *_kn(unified))
    rollouts = welch(_rollouts(ours), _rollouts(unified))
    _need(success, rollouts)
    return ArmResult(
        text=f"success {_points(success)}; rollouts {_diff(rollouts)}",
        verdict=_verdict(success.lo > 0 and rollouts.hi < 0),
    )


def _sampler(pool: _Pool, arm: Arm) -> ArmResult:
    d = welch(
        _rollouts(pool.trials(EXPLORATION, arm.explorer)), _rollouts(pool.trials(EXPLORATION, arm.uniform_sampler))
    )
    _need(d)
    if d.hi < 0:
        return ArmResult(text=_diff(d), verdict=REPRODUCED, note="separated: QD fewer rollouts")
    if d.lo > 0:
        return ArmResult(text=_diff(d), verdict=NOT_REPRODUCED, note="separated: uniform fewer rollouts")
    return ArmResult(text=_diff(d), verdict=NOT_REPRODUCED, note="not shown to differ")


def _fit_of(row: TrialRow) -> str:
    """The residual model a trial was evaluated with (its run-folder path; one per fit of the study)."""
    return str(json.loads(row.config_json).get("residual_path"))


def _ran(rows: Sequence[TrialRow]) -> list[TrialRow]:
    return [r for r in rows if r.status == "done" and r.rollouts is not None]


def _residual_change(pool: _Pool, arm: Arm) -> ArmResult:
    base = _rollouts(pool.trials(arm.residual_campaign, arm.explorer))
    treated = _ran(pool.trials(arm.residual_campaign, arm.residual))
    treat, fits = _rollouts(treated), [_fit_of(r) for r in treated]
    d = bootstrap_percent_change(base, treat, treatment_groups=fits)
    _need(d)
    n_fits = len(set(fits))
    text = f"{d.value:+.1f}% [{d.lo:.1f}, {d.hi:.1f}] ({np.mean(treat):.1f} vs {np.mean(base):.1f} rollouts)"
    note = f"{n_fits} residual fits, resampled by fit" if n_fits > 1 else "one residual fit"
    return ArmResult(text=text, verdict=_verdict(d.value <= -40.0), note=note)


def _residual_level(pool: _Pool, arm: Arm) -> ArmResult:
    treated = _ran(pool.trials(arm.residual_campaign, arm.residual))
    fits = [_fit_of(r) for r in treated]
    values = _rollouts(treated)
    d = bootstrap_mean(values, fits) if len(set(fits)) > 1 else mean_interval(values)
    _need(d)
    return ArmResult(text=_mean(d), verdict=_verdict(d.hi < 10))


CLAIMS = (
    Claim(
        campaign=NOISE,
        text="~100% success for sigma 0.05-0.15 m",
        rule="every task's success pooled over sigma <= 0.15 m has a 95% Wilson lower bound >= 90%",
        paper="~100% (0.05-0.15 m)",
        evaluate=_noise_plateau,
    ),
    Claim(
        campaign=NOISE,
        text="a notable drop in success at sigma 0.20 m",
        rule="success at 0.20 m minus at 0.15 m, pooled over tasks: Newcombe 95% upper bound < 0",
        paper="notable drop at 0.20 m",
        evaluate=_noise_drop,
    ),
    Claim(
        campaign=NOISE,
        text="rollouts rise with noise",
        rule="mean rollouts at the largest sigma minus at the smallest, pooled over tasks: Welch 95% lower bound > 0",
        paper="rollouts rise with sigma",
        evaluate=_noise_rollouts,
    ),
    Claim(
        campaign=NOISE,
        text="move needs more rollouts than pick and push",
        rule="mean rollouts of move minus of pick + push, sigma <= 0.15 m: Welch 95% lower bound > 0",
        paper="move > pick, push",
        evaluate=_noise_move,
    ),
    Claim(
        campaign=COMPRESSION,
        text="SQUISH-E beats uniform 5, 10 and 20 Hz",
        rule=(
            "SQUISH-E minus each rate, pooled over tasks: better on rollouts (Welch upper < 0) or success "
            "(Newcombe lower > 0), and no interval showing it worse, for every rate"
        ),
        paper="SQUISH-E beats every uniform rate",
        evaluate=_squishe,
    ),
    Claim(
        campaign=COMPRESSION,
        text="more waypoints cost more rollouts",
        rule="mean rollouts of uniform 20 Hz minus 5 Hz, pooled over tasks: Welch 95% lower bound > 0",
        paper="rollouts rise with the number of waypoints",
        evaluate=_waypoints,
    ),
    Claim(
        campaign=EXPLORATION,
        text="the grasp/task split beats unified BO",
        rule="arm minus unified-bo, pooled over tasks: success Newcombe lower > 0 and rollouts Welch upper < 0",
        paper="split >= 92% vs unified <= ~70% (push)",
        evaluate=_split,
    ),
    Claim(
        campaign=EXPLORATION,
        text="the QD grasp sampler finds grasps faster than a uniform sampler",
        rule="mean rollouts, arm minus its uniform-sampler variant, pooled over tasks: Welch 95% upper bound < 0",
        paper="QD faster than uniform",
        evaluate=_sampler,
    ),
    Claim(
        campaign="residual",
        text="more than 40% fewer rollouts with the residual",
        rule=(
            "percent change of mean rollouts, residual vs without, pooled over tasks: point estimate <= -40% "
            "(95% percentile bootstrap, 2,000 resamples, seed 0; with several fits, the treated trials resampled by "
            "fit)"
        ),
        paper="> 40% fewer",
        evaluate=_residual_change,
    ),
    Claim(
        campaign="residual",
        text="fewer than 10 rollouts with the residual",
        rule="mean rollouts of the residual variant, pooled over tasks: upper 95% bound < 10 (mean + 1.96 SEM; "
        "with several fits, a bootstrap resampled by fit)",
        paper="< 10",
        evaluate=_residual_level,
    ),
)


@dataclass(frozen=True, kw_only=True)
class ClaimRow:
    """A claim with each arm's result (``ARMS`` order)."""

    claim: Claim
    arms: tuple[ArmResult, ...]

    def cells(self) -> list[str]:
        verdict = "; ".join(f"{arm.label}: {res.summary}" for arm, res in zip(ARMS, self.arms, strict=True))
        return [self.claim.cell, self.claim.paper, *(res.text for res in self.arms), verdict]


def _evaluate(claim: Claim, pool: _Pool, arm: Arm) -> ArmResult:
    try:
        return claim.evaluate(pool, arm)
    except _NotMeasured as exc:
        return ArmResult(text=f"- ({exc})", verdict=NOT_MEASURED)


def claim_rows(campaigns: Iterable[CampaignTrials]) -> list[ClaimRow]:
    """Every claim, evaluated for both arms on the campaigns given."""
    pool = _Pool(campaigns)
    return [ClaimRow(claim=c, arms=tuple(_evaluate(c, pool, arm) for arm in ARMS)) for c in CLAIMS]


def has_paper_campaigns(campaigns: Iterable[CampaignTrials]) -> bool:
    """Whether any campaign is one of the paper studies (the report shows the claims table only then)."""
    return any(c.name in PAPER_CAMPAIGNS for c in campaigns)


def claims_table(campaigns: Iterable[CampaignTrials]) -> tuple[list[str], list[list[str]]]:
    """(headers, rows) of the claims table."""
    return list(HEADERS), [row.cells() for row in claim_rows(campaigns)]


def claims_markdown(campaigns: Iterable[CampaignTrials]) -> str:
    """The claims table as Markdown (for reports/BENCHMARKS.md), rendered as the report renders it."""
    from view_core.report.document import Block, render_markdown

    headers, rows = claims_table(campaigns)
    return render_markdown([Block("table", headers=headers, rows=rows)])


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m view_core.report.claims DB``: print the claims table of the database's campaigns."""
    from view_core.errors import ViewilError
    from view_core.report.data import load_campaigns

    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1 or args[0].startswith("-"):
        print("usage: python -m view_core.report.claims DB", file=sys.stderr)
        return 2
    try:
        datas = load_campaigns(args[0], rollouts=False)
    except ViewilError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    sys.stdout.write(claims_markdown(datas))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
