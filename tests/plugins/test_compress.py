"""Tests of viewil_compress: SQUISH-E (hand-made cases, a brute-force reference, properties) and UniformRate."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from viewil_compress import SquishE, UniformRate, contact_change_indices, polyline_sed, sed, squish_e, uniform_rate

from view_core.errors import ConfigError, ShapeError
from view_core.interfaces import Compressor
from view_core.model import Trajectory
from view_core.registry import Registry

HZ = 20.0


def traj(positions: np.ndarray, contact: np.ndarray | None = None, times: np.ndarray | None = None) -> Trajectory:
    n = positions.shape[0]
    return Trajectory(
        times_s=np.arange(n) / HZ if times is None else times,
        positions_m=positions,
        contact=np.zeros(n, bool) if contact is None else contact,
        gripper=np.zeros(n),
    )


def segments(*corners: tuple[float, float, float], steps: int = 10) -> np.ndarray:
    """A constant-speed polyline through ``corners`` with ``steps`` samples per segment (corners included once)."""
    c = np.asarray(corners, dtype=float)
    parts = [c[:1]]
    for a, b in itertools.pairwise(c):
        parts.append(a + np.linspace(0, 1, steps + 1)[1:, None] * (b - a))
    return np.concatenate(parts)


def reference_squish_e(t: np.ndarray, p: np.ndarray, ratio: float, mu: float, forced: set[int]) -> list[int]:
    """SQUISH-E written the slow, obvious way: a list of kept samples and a linear scan for the minimum."""
    n = len(t)
    if n <= 2:
        return list(range(n))
    forced = forced | {0, n - 1}
    pi = [0.0] * n

    def priority(q: list[int], k: int) -> float:
        if q[k] in forced or k == 0 or k == len(q) - 1:
            return math.inf
        i, a, b = q[k], q[k - 1], q[k + 1]
        r = (t[i] - t[a]) / (t[b] - t[a])
        return pi[i] + math.dist(p[i], [xa + r * (xb - xa) for xa, xb in zip(p[a], p[b], strict=True)])

    def reduce(q: list[int], limit: float) -> bool:
        prios = [priority(q, k) for k in range(len(q))]
        best = min(range(len(q)), key=lambda k: (prios[k], q[k]))
        if prios[best] == math.inf or prios[best] > limit:
            return False
        pi[q[best - 1]] = max(pi[q[best - 1]], prios[best])
        pi[q[best + 1]] = max(pi[q[best + 1]], prios[best])
        del q[best]
        return True

    q: list[int] = []
    beta = 4
    for i in range(n):
        if (i + 1) / ratio >= beta:
            beta += 1
        q.append(i)
        while len(q) >= beta and reduce(q, math.inf):
            pass
    while reduce(q, mu):
        pass
    return q


# --- SED ---------------------------------------------------------------------------------------------------------


def test_sed_is_time_synchronised_not_perpendicular() -> None:
    t = np.array([0.0, 1.0, 4.0])
    p = np.array([[0.0, 0, 0], [2.0, 1, 0], [4.0, 0, 0]])
    # at t=1 the segment point is (1, 0, 0); the perpendicular foot would be (2, 0, 0) at distance 1
    assert sed(t, p, 1, 0, 2) == pytest.approx(math.sqrt(2.0), abs=1e-15)


def test_sed_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.01, 0.2, 30))
    p = rng.normal(size=(30, 3))
    for _ in range(200):
        a, i, b = np.sort(rng.choice(30, size=3, replace=False))
        frac = (t[i] - t[a]) / (t[b] - t[a])
        expected = math.sqrt(sum((p[i, d] - (p[a, d] + frac * (p[b, d] - p[a, d]))) ** 2 for d in range(3)))
        assert sed(t, p, i, a, b) == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_polyline_sed_matches_time_interpolation() -> None:
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.01, 0.2, 50))
    p = rng.normal(size=(50, 3))
    kept = np.array([0, 7, 8, 30, 49])
    replay = np.stack([np.interp(t, t[kept], p[kept, d]) for d in range(3)], axis=1)
    np.testing.assert_allclose(polyline_sed(t, p, kept), np.linalg.norm(p - replay, axis=1), rtol=1e-12, atol=1e-15)
    assert np.all(polyline_sed(t, p, kept)[kept] == 0)


def test_polyline_sed_needs_endpoints() -> None:
    with pytest.raises(ShapeError, match="first"):
        polyline_sed(np.arange(5.0), np.zeros((5, 3)), np.array([0, 3]))


# --- SQUISH-E: hand-made cases -----------------------------------------------------------------------------------


def test_constant_speed_line_keeps_only_endpoints() -> None:
    p = segments((0.3, -0.2, 0.8), (0.6, 0.3, 0.7), steps=39)
    assert squish_e(np.arange(40) / HZ, p, mu_m=1e-6).tolist() == [0, 39]


def test_l_shape_keeps_the_corner() -> None:
    p = segments((0.3, 0.0, 0.8), (0.6, 0.0, 0.8), (0.6, 0.3, 0.8), steps=20)
    assert squish_e(np.arange(41) / HZ, p, mu_m=0.01).tolist() == [0, 20, 40]


def test_stop_on_a_straight_line_is_kept_because_time_matters() -> None:
    # the hand pauses 10 samples at x=0.5 on a straight line: zero perpendicular error, large SED
    x = np.concatenate([np.linspace(0.3, 0.5, 11), np.full(10, 0.5), np.linspace(0.5, 0.7, 11)[1:]])
    p = np.stack([x, np.zeros_like(x), np.full_like(x, 0.8)], axis=1)
    kept = squish_e(np.arange(len(x)) / HZ, p, mu_m=0.01).tolist()
    assert kept == [0, 10, 20, len(x) - 1]


def test_contact_changes_are_kept() -> None:
    p = segments((0.3, -0.2, 0.8), (0.6, 0.3, 0.7), steps=39)
    contact = np.zeros(40, bool)
    contact[12:25] = True
    assert SquishE().compress(traj(p, contact)).tolist() == [0, 12, 24, 25, 39]
    assert SquishE(keep_contact_changes=False).compress(traj(p, contact)).tolist() == [0, 39]


def test_pick_demo_gives_the_papers_waypoints() -> None:
    # start -> above the cup -> down to the grasp -> lift, 20 Hz, with ~3 mm tracking wiggle
    p = segments((0.31, 0.0, 1.11), (0.5, 0.1, 0.8), (0.5, 0.1, 0.7), (0.5, 0.1, 0.85), steps=13)
    p = p + np.random.default_rng(0).normal(scale=0.001, size=p.shape)
    contact = np.zeros(len(p), bool)
    contact[26:] = True
    kept = SquishE().compress(traj(p, contact))
    assert kept.tolist() == [0, 13, 26, len(p) - 1]


def test_contact_change_indices() -> None:
    c = np.array([1, 1, 0, 0, 1, 0, 1, 1, 1], bool)
    # runs [0,1], [4], [6,8]; the first free sample of each gap (2 and 5) is kept so the runs never merge
    assert contact_change_indices(c).tolist() == [0, 1, 2, 4, 5, 6, 8]
    # a release before the recording ends keeps the sample where the hand lets go
    assert contact_change_indices(np.array([0, 1, 1, 0, 0], bool)).tolist() == [1, 2, 3]
    assert contact_change_indices(np.array([0, 1, 1], bool)).tolist() == [1, 2]
    assert contact_change_indices(np.zeros(4, bool)).tolist() == []


def test_ratio_mode_keeps_n_over_lambda_on_generic_data() -> None:
    rng = np.random.default_rng(5)
    p = np.cumsum(rng.normal(scale=0.01, size=(200, 3)), axis=0)
    for ratio in (1.0, 2.0, 7.5, 10.0, 100.0):
        kept = squish_e(np.arange(200) / HZ, p, ratio=ratio)
        assert len(kept) == min(200, max(3, math.floor(200 / ratio)))


def test_ratio_one_and_zero_mu_keep_everything_generic() -> None:
    p = np.random.default_rng(6).normal(size=(25, 3))
    assert squish_e(np.arange(25) / HZ, p).tolist() == list(range(25))


def test_tiny_inputs() -> None:
    assert squish_e(np.zeros(0), np.zeros((0, 3)), mu_m=1.0).tolist() == []
    assert squish_e(np.zeros(1), np.zeros((1, 3)), mu_m=1.0).tolist() == [0]
    assert squish_e(np.arange(2.0), np.zeros((2, 3)), mu_m=1.0).tolist() == [0, 1]
    assert squish_e(np.arange(3.0), np.zeros((3, 3)), mu_m=1.0).tolist() == [0, 2]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"ratio": 0.5}, "ratio"),
        ({"ratio": math.nan}, "ratio"),
        ({"mu_m": -0.01}, "mu_m"),
        ({"mu_m": math.inf}, "mu_m"),
    ],
)
def test_bad_parameters_are_named(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ConfigError, match=field) as err:
        SquishE(**kwargs)
    assert err.value.key == field
    with pytest.raises(ConfigError, match=field):
        squish_e(np.arange(5.0), np.zeros((5, 3)), **kwargs)


def test_bad_arrays_are_rejected() -> None:
    with pytest.raises(ShapeError, match="strictly increasing"):
        squish_e(np.array([0.0, 1.0, 1.0]), np.zeros((3, 3)))
    with pytest.raises(ShapeError, match="positions_m"):
        squish_e(np.arange(4.0), np.zeros((3, 3)))
    with pytest.raises(ShapeError, match="keep"):
        squish_e(np.arange(4.0), np.zeros((4, 3)), keep=np.array([4]))
    with pytest.raises(ShapeError, match="keep"):
        squish_e(np.arange(4.0), np.zeros((4, 3)), keep=np.array([0.5]))


def test_deterministic() -> None:
    rng = np.random.default_rng(7)
    p = np.cumsum(rng.normal(scale=0.01, size=(500, 3)), axis=0)
    t = np.cumsum(rng.uniform(0.04, 0.06, 500))
    contact = rng.random(500) < 0.1
    first = SquishE(ratio=3.0, mu_m=0.01).compress(traj(p, contact, t))
    second = SquishE(ratio=3.0, mu_m=0.01).compress(traj(p, contact, t))
    assert first.dtype == np.int64
    np.testing.assert_array_equal(first, second)


# --- SQUISH-E: properties ----------------------------------------------------------------------------------------


@st.composite
def paths(draw: st.DrawFn, max_n: int = 60) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = draw(st.integers(0, max_n))
    steps = draw(arrays(np.float64, n, elements=st.floats(0.001, 0.2)))
    moves = draw(arrays(np.float64, (n, 3), elements=st.floats(-0.05, 0.05)))
    contact = draw(arrays(np.bool_, n))
    return np.cumsum(steps), np.cumsum(moves, axis=0), contact


def check_output(kept: np.ndarray, n: int) -> None:
    assert kept.dtype == np.int64
    assert np.all(np.diff(kept) > 0)
    if n:
        assert kept[0] == 0 and kept[-1] == n - 1


@settings(max_examples=150, deadline=None)
@given(paths(), st.floats(0.0, 0.05))
def test_error_bound_mode_keeps_every_removed_sample_within_mu(path: tuple, mu: float) -> None:
    t, p, contact = path
    kept = squish_e(t, p, mu_m=mu, keep=contact_change_indices(contact))
    check_output(kept, len(t))
    assert set(contact_change_indices(contact)) <= set(kept.tolist())
    if len(t):
        assert polyline_sed(t, p, kept).max() <= mu + 1e-9


@settings(max_examples=150, deadline=None)
@given(paths(), st.floats(1.0, 20.0), st.floats(0.0, 0.05))
def test_ratio_mode_size_bound(path: tuple, ratio: float, mu: float) -> None:
    t, p, contact = path
    forced = contact_change_indices(contact)
    kept = squish_e(t, p, ratio=ratio, mu_m=mu, keep=forced)
    check_output(kept, len(t))
    n = len(t)
    interior_forced = len(set(forced.tolist()) - {0, n - 1})
    # the streaming phase holds at most beta - 1 = max(3, floor(n / ratio)) samples unless forced ones fill it
    assert len(kept) <= max(min(n, max(3, math.floor(n / ratio))), 2 + interior_forced)


@settings(max_examples=100, deadline=None)
@given(paths(max_n=40), st.floats(1.0, 8.0), st.floats(0.0, 0.05))
def test_heap_implementation_matches_the_reference(path: tuple, ratio: float, mu: float) -> None:
    t, p, contact = path
    forced = contact_change_indices(contact)
    kept = squish_e(t, p, ratio=ratio, mu_m=mu, keep=forced)
    expected = reference_squish_e(t.tolist(), p.tolist(), ratio, mu, set(forced.tolist()))
    assert kept.tolist() == expected


def test_heap_matches_reference_on_a_long_path() -> None:
    # long enough for the heap to purge stale entries many times
    rng = np.random.default_rng(8)
    t = np.cumsum(rng.uniform(0.01, 0.1, 400))
    p = np.cumsum(rng.normal(scale=0.02, size=(400, 3)), axis=0)
    for ratio, mu in [(1.0, 0.03), (5.0, 0.0), (2.0, 0.01)]:
        assert squish_e(t, p, ratio=ratio, mu_m=mu).tolist() == reference_squish_e(t, p.tolist(), ratio, mu, set())


# --- UniformRate ---------------------------------------------------------------------------------------------------


def test_uniform_at_the_recording_rate_keeps_all() -> None:
    p = np.zeros((40, 3))
    assert UniformRate(rate_hz=20.0).compress(traj(p)).tolist() == list(range(40))


def test_uniform_5hz_keeps_every_fourth_and_the_end_but_not_contacts() -> None:
    p = np.zeros((40, 3))
    contact = np.zeros(40, bool)
    contact[9:19] = True
    kept = UniformRate(rate_hz=5.0).compress(traj(p, contact)).tolist()
    assert kept == [*range(0, 40, 4), 39]  # the last sample is kept; the grasp frame (9) is not forced


def test_uniform_10hz_default() -> None:
    assert UniformRate().compress(traj(np.zeros((40, 3)))).tolist() == [*range(0, 40, 2), 39]
    assert UniformRate().compress(traj(np.zeros((41, 3)))).tolist() == list(range(0, 41, 2))  # 40 is a tick


def test_uniform_is_robust_to_jitter() -> None:
    rng = np.random.default_rng(9)
    t = np.arange(200) / HZ + rng.uniform(-0.012, 0.012, 200)  # under a quarter of the 50 ms interval
    assert uniform_rate(t, rate_hz=5.0).tolist() == [*range(0, 200, 4), 199]
    assert uniform_rate(t, rate_hz=20.0).tolist() == list(range(200))


def test_uniform_skips_ticks_in_a_gap() -> None:
    t = np.concatenate([np.arange(10) / HZ, 2.0 + np.arange(10) / HZ])  # a 1.55 s gap after sample 9
    assert uniform_rate(t, rate_hz=5.0).tolist() == [0, 4, 8, 10, 14, 18, 19]


def test_uniform_tiny_and_bad_inputs() -> None:
    assert uniform_rate(np.zeros(0), rate_hz=5.0).tolist() == []
    assert uniform_rate(np.zeros(1), rate_hz=5.0).tolist() == [0]
    for bad in (0.0, -5.0, math.inf, math.nan):
        with pytest.raises(ConfigError, match="rate_hz"):
            UniformRate(rate_hz=bad)


# --- registration ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "cls"), [("squishe", SquishE), ("uniform", UniformRate)])
def test_entry_points_load(name: str, cls: type) -> None:
    registry = Registry()
    assert registry.load("compressors", name) is cls
    obj = registry.create("compressors", name)
    assert isinstance(obj, Compressor)
    kept = obj.compress(traj(segments((0.3, 0, 0.8), (0.6, 0, 0.8), steps=39)))
    assert kept.dtype == np.int64 and kept[0] == 0 and np.all(np.diff(kept) > 0)
