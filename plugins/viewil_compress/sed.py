"""Synchronized Euclidean distance (SED): how far a sample lies from where a simplified path puts it *at its time*.

Unlike the perpendicular distance, SED compares a sample with the point that moves at constant velocity between two
kept samples, so a stop or a speed change on a straight line counts as error. SQUISH-E uses it as its priority
(docs/decisions.md#sed.synchronised).
"""

from __future__ import annotations

import numpy as np

from view_core.arrays import as_array
from view_core.errors import ShapeError

__all__ = ["sed", "polyline_sed", "check_times"]


def check_times(name: str, times_s: object) -> np.ndarray:
    """``times_s`` as a read-only (N,) float64 array, finite and strictly increasing (SED divides by time gaps)."""
    t = as_array(name, times_s, (None,))
    if t.shape[0] > 1:
        steps = np.diff(t)
        if np.any(steps <= 0):
            i = int(np.argmax(steps <= 0))
            raise ShapeError(f"{name}: times must be strictly increasing; t[{i}]={t[i]} >= t[{i + 1}]={t[i + 1]}")
    return t


def sed(times_s: np.ndarray, positions_m: np.ndarray, i: object, a: object, b: object) -> np.ndarray:
    """SED of samples ``i`` to the segments from sample ``a`` to sample ``b``.

    times_s: (N,) seconds; positions_m: (N, d) metres; i, a, b: integer indices (any broadcastable shapes) with
    t[a] < t[b]. Returns metres, the broadcast shape of the indices. The segment point at t[i] is
    p[a] + (t[i] - t[a]) / (t[b] - t[a]) * (p[b] - p[a]), extrapolated when t[i] lies outside [t[a], t[b]].
    """
    t = np.asarray(times_s, dtype=np.float64)
    p = np.asarray(positions_m, dtype=np.float64)
    i, a, b = np.broadcast_arrays(np.asarray(i), np.asarray(a), np.asarray(b))
    r = (t[i] - t[a]) / (t[b] - t[a])
    on_segment = p[a] + r[..., None] * (p[b] - p[a])
    return np.linalg.norm(p[i] - on_segment, axis=-1)


def polyline_sed(times_s: np.ndarray, positions_m: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """SED of every sample to the polyline through the ``kept`` samples, interpolated in time.

    kept: (K,) strictly increasing indices holding the first and the last sample. Returns (N,) metres, zero at the
    kept samples: the error a consumer sees when it replays only the kept samples at their times.
    """
    t = np.asarray(times_s, dtype=np.float64)
    p = np.asarray(positions_m, dtype=np.float64)
    k = np.asarray(kept, dtype=np.int64)
    n = t.shape[0]
    if k.ndim != 1 or k.shape[0] == 0 or k[0] != 0 or k[-1] != n - 1:
        raise ShapeError(f"polyline_sed.kept: must hold the first (0) and last ({n - 1}) samples, got {k.tolist()}")
    if np.any(np.diff(k) <= 0):
        raise ShapeError(f"polyline_sed.kept: indices must be strictly increasing, got {k.tolist()}")
    # the kept neighbours of each sample: a = last kept <= j, b = the next kept after a (b = a at the last sample)
    slot = np.searchsorted(k, np.arange(n), side="right") - 1
    a = k[slot]
    b = k[np.minimum(slot + 1, k.shape[0] - 1)]
    out = np.zeros(n)
    inner = a != b
    out[inner] = sed(t, p, np.arange(n)[inner], a[inner], b[inner])
    return out
