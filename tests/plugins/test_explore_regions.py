import numpy as np
import pytest
from viewil_explore.regions import cvt_centroids, grasp_box, local_box, task_box

from view_core.errors import ConfigError, ShapeError
from view_core.model import Box

WS = Box(lower=np.array([0.1, -0.5, 0.63]), upper=np.array([0.8, 0.5, 1.4]))
BIG = Box(lower=np.full(3, -10.0), upper=np.full(3, 10.0))


def test_box_spans_the_extended_diagonal_exactly_without_the_cube():
    o, h = np.array([0.5, 0.0, 0.7]), np.array([0.3, 0.1, 0.9])
    j = (h - o) / np.linalg.norm(h - o)
    b = grasp_box(h, o, delta_m=0.05, object_margin_m=0.0, workspace=BIG)
    ends = np.stack([o - 0.05 * j, h + 0.05 * j])
    assert np.allclose(b.lower, ends.min(axis=0)) and np.allclose(b.upper, ends.max(axis=0))
    assert b.contains(h) and b.contains(o)
    # Delta extends the box past both points along every axis the diagonal moves in
    assert np.all(b.lower < np.minimum(o, h)) and np.all(b.upper > np.maximum(o, h))


def test_box_unites_the_object_cube_and_contains_both_points():
    o, h = np.array([0.5, 0.0, 0.7]), np.array([0.52, 0.2, 0.72])
    b = grasp_box(h, o, delta_m=0.05, object_margin_m=0.07, workspace=BIG)
    assert b.contains(h) and b.contains(o)
    assert np.all(b.lower <= o - 0.07 + 1e-12) and np.all(b.upper >= o + 0.07 - 1e-12)
    no_cube = grasp_box(h, o, delta_m=0.05, object_margin_m=0.0, workspace=BIG)
    assert np.all(b.lower <= no_cube.lower) and np.all(b.upper >= no_cube.upper)
    # along x the diagonal barely moves, so only the cube gives the search any width around the object there
    assert no_cube.upper[0] - no_cube.lower[0] < 0.04 < b.upper[0] - b.lower[0]


def test_box_is_clipped_to_the_workspace():
    o, h = np.array([0.5, 0.0, 0.65]), np.array([0.78, 0.45, 0.6])  # the hand prior is below the table
    b = grasp_box(h, o, delta_m=0.05, object_margin_m=0.07, workspace=WS)
    assert np.all(b.lower >= WS.lower) and np.all(b.upper <= WS.upper)
    assert b.lower[2] == WS.lower[2] and b.upper[0] == WS.upper[0]
    assert b.contains(WS.clip(h)) and b.contains(o)


def test_coincident_hand_and_object_give_the_cube():
    o = np.array([0.5, 0.0, 0.7])
    b = grasp_box(o, o, delta_m=0.05, object_margin_m=0.07, workspace=BIG)
    assert np.allclose(b.lower, o - 0.07) and np.allclose(b.upper, o + 0.07)


def test_box_parameters_are_checked():
    with pytest.raises(ConfigError, match="delta_m"):
        grasp_box(np.zeros(3), np.ones(3), delta_m=-1, object_margin_m=0.07, workspace=BIG)
    with pytest.raises(ShapeError, match="hand_m"):
        grasp_box(np.zeros(2), np.ones(3), delta_m=0.05, object_margin_m=0.07, workspace=BIG)


def test_task_box_is_the_start_cube_when_the_object_lies_inside_it():
    x, o = np.array([0.5, 0.0, 0.8]), np.array([0.45, 0.1, 0.75])
    b = task_box(x, o, delta_m=0.3, object_margin_m=0.05, workspace=BIG)
    assert np.allclose(b.lower, x - 0.3) and np.allclose(b.upper, x + 0.3)


def test_task_box_reaches_the_demonstrated_object_a_far_prior_misses():
    # as in push trial 9 of the noise study at sigma 0.15 m: the prior's push end far above the table (made-up
    # coordinates in this file's workspace, not that trial's)
    x, o = np.array([0.5, 0.0, 1.1]), np.array([0.62, 0.24, 0.68])
    cube = Box(lower=x - 0.3, upper=x + 0.3)
    assert not cube.contains(o)
    b = task_box(x, o, delta_m=0.3, object_margin_m=0.05, workspace=WS)
    assert b.contains(o) and b.contains(np.array([0.62, 0.24, 0.7]))  # where the hand pushes the cup from
    assert np.all(b.lower >= WS.lower) and np.all(b.upper <= WS.upper)
    # it only grows where the object lies outside: along x the start's cube already covered it
    assert np.allclose([b.lower[0], b.upper[0]], [0.2, 0.8]) and np.isclose(b.lower[2], WS.lower[2])
    with pytest.raises(ConfigError, match="object_margin_m"):
        task_box(x, o, delta_m=0.3, object_margin_m=-0.1, workspace=WS)


def test_local_box_is_centred_and_cut_by_the_outer_box():
    outer = Box(lower=np.zeros(3), upper=np.ones(3))
    inner = local_box(np.array([0.5, 0.5, 0.5]), 0.1, outer)
    assert np.allclose(inner.lower, 0.4) and np.allclose(inner.upper, 0.6)
    edge = local_box(np.array([0.02, 0.5, 0.97]), 0.1, outer)
    assert np.allclose(edge.lower, [0.0, 0.4, 0.87]) and np.allclose(edge.upper, [0.12, 0.6, 1.0])


def covering_radius(points, box, rng):
    probe = rng.uniform(box.lower, box.upper, size=(20000, box.dim))
    return np.linalg.norm(probe[:, None] - points[None], axis=2).min(axis=1).max()


def nearest_neighbour(points):
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


def test_cvt_centroids_lie_in_the_box_and_are_well_spread():
    box = Box(lower=np.array([0.3, -0.1, 0.63]), upper=np.array([0.55, 0.15, 0.8]))
    c = cvt_centroids(box, n_regions=50, n_samples=5000, seed=0)
    assert c.shape == (50, 3) and np.all(box.contains(c))
    rng = np.random.default_rng(1)
    uniform = rng.uniform(box.lower, box.upper, size=(50, 3))
    # well spread: no two centroids nearly coincide, and every point of B is closer to some centroid than with
    # as many uniform points (a CVT minimises exactly this kind of quantisation error)
    assert nearest_neighbour(c).min() > 2 * nearest_neighbour(uniform).min()
    assert covering_radius(c, box, rng) < 0.75 * covering_radius(uniform, box, rng)
    # equal-volume regions: each centroid's Voronoi cell gets between half and twice the mean share of samples
    probe = rng.uniform(box.lower, box.upper, size=(20000, 3))
    share = np.bincount(np.linalg.norm(probe[:, None] - c[None], axis=2).argmin(axis=1), minlength=50) / 20000
    assert share.min() > 0.5 / 50 and share.max() < 2.0 / 50


def test_cvt_is_deterministic_per_seed():
    box = Box(lower=np.zeros(3), upper=np.ones(3))
    a = cvt_centroids(box, n_regions=20, n_samples=1000, seed=4)
    assert np.array_equal(a, cvt_centroids(box, n_regions=20, n_samples=1000, seed=4))
    assert not np.array_equal(a, cvt_centroids(box, n_regions=20, n_samples=1000, seed=5))


def test_cvt_handles_flat_boxes_and_checks_sizes():
    flat = Box(lower=np.array([0.0, 0.0, 0.7]), upper=np.array([1.0, 1.0, 0.7]))
    c = cvt_centroids(flat, n_regions=10, n_samples=500, seed=0)
    assert np.all(c[:, 2] == 0.7)
    point = Box(lower=np.full(3, 0.2), upper=np.full(3, 0.2))
    assert np.all(cvt_centroids(point, n_regions=4, n_samples=10, seed=0) == 0.2)
    with pytest.raises(ShapeError, match="n_samples"):
        cvt_centroids(flat, n_regions=10, n_samples=5, seed=0)
