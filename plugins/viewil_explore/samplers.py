"""High-level grasp samplers: which unvisited CVT centroid to try next (paper section 4.3, eq. 2-3)."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from view_core.arrays import as_array
from view_core.checks import Seed, seed_sequence
from view_core.errors import ShapeError
from view_core.interfaces import Sampler
from view_core.params import NoParams, Params

__all__ = ["UniformSampler", "ViewSampler", "ViewSamplerParams", "distance_terms", "normalise", "view_scores"]

#: variances below this (m^2) count as zero: exactly equidistant candidates would otherwise give 1/nu = inf
#: (docs/decisions.md#sampler.normalised_terms)
_NU_FLOOR = 1e-12
#: scores this close count as a tie, broken by the sampler's generator
_TIE = 1e-12


def _check(unvisited: np.ndarray, visited: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u = as_array("unvisited", unvisited, (None, None))
    v = as_array("visited", visited, (None, u.shape[1]))
    if u.shape[0] == 0:
        raise ShapeError("unvisited: expected at least one candidate row, got none")
    if v.shape[0] == 0:
        raise ShapeError("visited: expected at least one visited row (V >= 1), got none")
    return u, v


def normalise(values: np.ndarray) -> np.ndarray:
    """Min-max scale to [0, 1]; all equal -> all 0 (the term then says nothing and drops out)."""
    lo, hi = float(values.min()), float(values.max())
    if not hi > lo:
        return np.zeros_like(values)
    return (values - lo) / (hi - lo)


def distance_terms(unvisited: np.ndarray, visited: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(D, nu) per unvisited row (U,), (U,).

    D: mean Euclidean distance to the min(k, V) nearest visited points; nu: variance of the distances to all
    visited points (units of the points, and their square).
    """
    u, v = _check(unvisited, visited)
    dist = np.linalg.norm(u[:, None, :] - v[None, :, :], axis=2)  # (U, V)
    kk = min(k, v.shape[0])
    return np.sort(dist, axis=1)[:, :kk].mean(axis=1), dist.var(axis=1)


def view_scores(unvisited: np.ndarray, visited: np.ndarray, k: int) -> np.ndarray:
    """Eq. 3's score per unvisited row: D_norm + (1/nu)_norm, in [0, 2].

    nu is floored at 1e-12 m^2 before inverting. Both terms are min-max normalised over the unvisited set, so neither
    unit nor scale lets one swamp the other (docs/decisions.md#sampler.normalised_terms). With one visited point nu
    is 0 for every candidate: the term is constant and drops out, leaving pure distance.
    """
    d_knn, nu = distance_terms(unvisited, visited, k)
    return normalise(d_knn) + normalise(1.0 / np.maximum(nu, _NU_FLOOR))


class ViewSamplerParams(Params):
    """``ViewSampler``'s parameters (reasons: docs/decisions.md#sampler.k)."""

    k: int = Field(3, ge=1, description="visited neighbours averaged in the distance term D")


class ViewSampler(Sampler):
    """VIEW's sampler: the unvisited centroid far from what was tried and about equally far from all of it.

    Ties (equal scores within 1e-12) are broken uniformly with the sampler's own generator. Parameters:
    ``ViewSamplerParams``.
    """

    Params = ViewSamplerParams

    def __init__(self, *, seed: Seed, **params: Any) -> None:
        self.params = ViewSamplerParams.parse(self, params)
        self.k = self.params.k
        self._rng = np.random.default_rng(seed_sequence(seed))

    def select(self, unvisited: np.ndarray, visited: np.ndarray) -> int:
        score = view_scores(unvisited, visited, self.k)
        best = np.flatnonzero(score >= score.max() - _TIE)
        return int(best[0] if best.size == 1 else self._rng.choice(best))


class UniformSampler(Sampler):
    """A uniformly random unvisited centroid: CMA-ME's choice, the baseline VIEW's sampler is compared with."""

    Params = NoParams

    def __init__(self, *, seed: Seed) -> None:
        self._rng = np.random.default_rng(seed_sequence(seed))

    def select(self, unvisited: np.ndarray, visited: np.ndarray) -> int:
        u, _ = _check(unvisited, visited)
        return int(self._rng.integers(u.shape[0]))
