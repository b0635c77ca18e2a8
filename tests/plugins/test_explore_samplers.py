import numpy as np
import pytest
from scipy.stats import chisquare
from viewil_explore.samplers import UniformSampler, ViewSampler, distance_terms, normalise, view_scores

from view_core.errors import ConfigError, ShapeError
from view_core.registry import Registry


def test_with_one_visited_point_view_picks_the_farthest_centroid():
    visited = np.zeros((1, 3))
    unvisited = np.array([[0.1, 0, 0], [0.0, 0.9, 0.0], [0.5, 0, 0], [0.3, 0.3, 0.3]])
    assert ViewSampler(seed=0).select(unvisited, visited) == 1
    # nu is 0 for every candidate when V = 1, so its term drops out: the score is the normalised distance
    assert np.allclose(view_scores(unvisited, visited, k=3), normalise(np.linalg.norm(unvisited, axis=1)))


def test_variance_term_prefers_the_equidistant_far_point():
    # visited A=(0,0), B=(1,0). C2=(2,0) is farthest on average (1.5) but lopsided (distances 1 and 2);
    # C3=(0.5,1) is a little closer (1.118) and equidistant (variance 0); C1=(0.5,0.6) is equidistant but near.
    visited = np.array([[0.0, 0.0], [1.0, 0.0]])
    unvisited = np.array([[0.5, 0.6], [2.0, 0.0], [0.5, 1.0]])
    d_mean = np.linalg.norm(unvisited[:, None] - visited[None], axis=2).mean(axis=1)
    assert np.argmax(d_mean) == 1  # distance alone would take C2 ...
    assert ViewSampler(seed=0, k=3).select(unvisited, visited) == 2  # ... eq. 3 takes C3
    scores = view_scores(unvisited, visited, k=3)
    assert np.allclose(scores, [1.0, 1.0, 1.0 + (1.118034 - 0.781025) / (1.5 - 0.781025)], atol=1e-5)


def test_k_nearest_limits_the_distance_term():
    # X is near one visited point but far from the others; Y is moderately far from all three
    visited = np.array([[0.0, 0.0], [6.0, 0.0], [0.0, 6.0]])
    unvisited = np.array([[0.5, -3.0], [3.0, 3.0]])
    d1, nu = distance_terms(unvisited, visited, k=1)
    d3, _ = distance_terms(unvisited, visited, k=3)
    assert d1[1] > d1[0]  # nearest neighbour only: Y is farther
    assert d3[0] > d3[1]  # mean over all three: X is farther
    assert np.allclose(d3, np.linalg.norm(unvisited[:, None] - visited[None], axis=2).mean(axis=1))
    assert nu[1] == pytest.approx(0.0, abs=1e-12) and nu[0] > 1
    scores = view_scores(unvisited, visited, k=3)
    assert np.all((scores >= 0) & (scores <= 2))


def test_ties_are_broken_by_the_seeded_generator():
    visited = np.zeros((1, 2))
    unvisited = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])  # all equally far: a 4-way tie
    picks = [ViewSampler(seed=s).select(unvisited, visited) for s in range(40)]
    assert set(picks) == {0, 1, 2, 3}
    again = [ViewSampler(seed=s).select(unvisited, visited) for s in range(40)]
    assert picks == again


def test_uniform_sampler_is_uniform():
    # chi-square goodness of fit over 10 centroids, 5000 draws, fixed seed; alpha = 0.001
    sampler = UniformSampler(seed=123)
    unvisited, visited = np.zeros((10, 3)), np.zeros((1, 3))
    counts = np.bincount([sampler.select(unvisited, visited) for _ in range(5000)], minlength=10)
    assert chisquare(counts).pvalue > 0.001
    # and it is a real test: a sampler that never picks the last centroid fails it
    biased = counts.copy()
    biased[:9] += biased[9] // 9
    biased[9] = 0
    assert chisquare(biased).pvalue < 0.001


def test_samplers_check_their_inputs():
    for sampler in (ViewSampler(seed=0), UniformSampler(seed=0)):
        with pytest.raises(ShapeError, match="visited"):
            sampler.select(np.zeros((3, 3)), np.zeros((0, 3)))
        with pytest.raises(ShapeError, match="unvisited"):
            sampler.select(np.zeros((0, 3)), np.zeros((1, 3)))
        with pytest.raises(ShapeError, match="visited"):
            sampler.select(np.zeros((3, 3)), np.zeros((1, 2)))
    with pytest.raises(ConfigError, match="k"):
        ViewSampler(seed=0, k=0)


def test_samplers_are_registered_by_name():
    reg = Registry()
    assert isinstance(reg.create("samplers", "view", seed=0, k=5), ViewSampler)
    assert isinstance(reg.create("samplers", "uniform", seed=0), UniformSampler)
