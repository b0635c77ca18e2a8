"""Where the grasp search looks: the box B around hand and object (paper fig. 4), local boxes, and B's CVT."""

from __future__ import annotations

import numpy as np
from sklearn.cluster import KMeans

from view_core.arrays import as_array
from view_core.checks import Seed, check_int, check_real, int_seed, seed_sequence
from view_core.errors import ShapeError
from view_core.model import Box

__all__ = ["cvt_centroids", "grasp_box", "local_box", "task_box"]


def grasp_box(
    hand_m: np.ndarray,
    object_m: np.ndarray,
    *,
    delta_m: float,
    object_margin_m: float,
    workspace: Box,
) -> Box:
    """The grasp search box B, metres.

    The axis-aligned box circumscribing ``object_m - delta * j`` and ``hand_m + delta * j`` (j: the unit vector from
    object to hand, so the diagonal is extended by ``delta_m`` past both ends), united with the cube
    ``object_m +- object_margin_m``, then intersected with ``workspace`` (docs/decisions.md#split.delta_m). The
    object estimate is far more accurate than the hand prior, so the cube around it is covered however the diagonal
    falls (docs/decisions.md#split.object_margin_m). When hand and object coincide, j is undefined and taken as 0 (B
    is the cube).
    """
    h = as_array("grasp_box.hand_m", hand_m, (3,))
    o = as_array("grasp_box.object_m", object_m, (3,))
    delta = check_real("grasp_box", "delta_m", delta_m, low=0.0)
    margin = check_real("grasp_box", "object_margin_m", object_margin_m, low=0.0)
    gap = h - o
    norm = float(np.linalg.norm(gap))
    j = gap / norm if norm > 0 else np.zeros(3)
    a, b = o - delta * j, h + delta * j
    lower = np.minimum(np.minimum(a, b), o - margin)
    upper = np.maximum(np.maximum(a, b), o + margin)
    return Box(lower=lower, upper=upper).intersect(workspace)


def task_box(
    start_m: np.ndarray, object_m: np.ndarray, *, delta_m: float, object_margin_m: float, workspace: Box
) -> Box:
    """A task row's search box, metres: the cube ``start_m +- delta_m`` united with the cube ``object_m +-
    object_margin_m`` around the object's demonstrated position at that row, then intersected with ``workspace``.

    The hand carrying the object must come near where the demonstration's object was, so the box covers that point
    however far the noisy prior put the row (docs/decisions.md#split.task_object_margin_m).
    """
    x = as_array("task_box.start_m", start_m, (3,))
    o = as_array("task_box.object_m", object_m, (3,))
    delta = check_real("task_box", "delta_m", delta_m, low=0.0)
    margin = check_real("task_box", "object_margin_m", object_margin_m, low=0.0)
    lower = np.minimum(x - delta, o - margin)
    upper = np.maximum(x + delta, o + margin)
    return Box(lower=lower, upper=upper).intersect(workspace)


def local_box(centre_m: np.ndarray, radius_m: float, within: Box) -> Box:
    """The cube ``centre +- radius`` intersected with ``within`` (B_local of the low-level grasp search)."""
    c = as_array("local_box.centre_m", centre_m, (within.dim,))
    r = check_real("local_box", "radius_m", radius_m, low=0.0)
    return Box(lower=c - r, upper=c + r).intersect(within)


def cvt_centroids(box: Box, *, n_regions: int, n_samples: int, seed: Seed, n_init: int = 1) -> np.ndarray:
    """Centroidal Voronoi tessellation of ``box``: k-means (scikit-learn, seeded) on uniform samples.

    Returns (n_regions, d) centroids inside the box (a mean of points in a convex set stays in it), in a fixed order
    for a fixed seed. ``n_samples`` uniform points approximate the volume (how many: docs/decisions.md#view.n_samples).
    """
    m = check_int("cvt_centroids", "n_regions", n_regions, low=1)
    n = check_int("cvt_centroids", "n_samples", n_samples, low=1)
    if n < m:
        raise ShapeError(f"cvt_centroids: n_samples ({n}) must be >= n_regions ({m})")
    sample_seq, kmeans_seq = seed_sequence(seed).spawn(2)
    points = np.random.default_rng(sample_seq).uniform(box.lower, box.upper, size=(n, box.dim))
    if not np.any(box.upper > box.lower):
        return np.repeat(box.lower[None, :], m, axis=0)
    n_init = check_int("cvt_centroids", "n_init", n_init, low=1)
    km = KMeans(n_clusters=m, n_init=n_init, random_state=int_seed(kmeans_seq))
    km.fit(points)
    return box.clip(np.asarray(km.cluster_centers_, dtype=np.float64))
