"""The pure metrics of ``benchmarks/video_prior.py``: distance to a polyline, contact runs and their matching."""

from __future__ import annotations

from types import ModuleType

import numpy as np
import pytest


@pytest.fixture(scope="module")
def vp(load_benchmark) -> ModuleType:
    return load_benchmark("video_prior")


def test_distance_to_a_polyline_is_to_its_segments_not_its_vertices(vp):
    path = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    points = np.array(
        [
            [0.5, 0.3, 0.0],  # above the first segment's middle: 0.3 away, 0.58 from the nearest vertex
            [1.2, 0.5, 0.0],  # beside the second segment
            [-0.3, 0.0, 0.4],  # before the start: the distance to the first vertex
            [1.0, 1.0, 0.0],  # on a vertex
        ]
    )
    np.testing.assert_allclose(vp.polyline_distance_m(points, path), [0.3, 0.2, 0.5, 0.0], atol=1e-12)
    # a single vertex, and a repeated vertex (a zero-length segment), are points
    np.testing.assert_allclose(vp.polyline_distance_m(points[:1], path[:1]), [np.hypot(0.5, 0.3)])
    np.testing.assert_allclose(vp.polyline_distance_m(points[:1], path[[0, 0]]), [np.hypot(0.5, 0.3)])


def test_runs_are_the_inclusive_bounds_of_each_true_stretch(vp):
    assert vp.runs(np.array([0, 1, 1, 0, 0, 1, 0, 1], dtype=bool)) == [(1, 2), (5, 5), (7, 7)]
    assert vp.runs(np.zeros(4, dtype=bool)) == []
    assert vp.runs(np.ones(3, dtype=bool)) == [(0, 2)]


def test_each_true_interval_is_matched_to_the_found_one_overlapping_it_most(vp):
    truth = [(10, 20), (40, 50)]
    # found late by 2 and early by 1 on the first; the second split in two (the longer overlap wins, one extra)
    onsets, releases, extra = vp.match_intervals([(12, 19), (38, 41), (43, 52)], truth)
    assert onsets == [2, 3] and releases == [-1, 2] and extra == 1
    assert not vp.contact_ok(onsets, releases, extra, 2)
    assert vp.contact_ok([2, -2], [0, 1], 0, 2)
    # a true interval nothing overlaps is missed: None, and never within tolerance
    onsets, releases, extra = vp.match_intervals([(10, 20)], truth)
    assert onsets == [0, None] and releases == [0, None] and extra == 0
    assert not vp.contact_ok(onsets, releases, extra, 2)
    assert vp.match_intervals([], truth) == ([None, None], [None, None], 0)


def test_pixel_errors_use_only_the_frames_asked_for_with_both_pixels_known(vp):
    found = np.array([[0.0, 0.0], [3.0, 4.0], [np.nan, 1.0], [1.0, 1.0]])
    truth = np.array([[0.0, 1.0], [0.0, 0.0], [0.0, 0.0], [np.nan, 0.0]])
    use = np.array([True, True, True, True])
    np.testing.assert_allclose(vp.pixel_errors_px(found, truth, use), [1.0, 5.0])
    np.testing.assert_allclose(vp.pixel_errors_px(found, truth, np.array([False, True, True, True])), [5.0])
