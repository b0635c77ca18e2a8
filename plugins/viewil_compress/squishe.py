"""SQUISH-E trajectory compression (Muckell et al., GeoInformatica 18, 2014), as VIEW uses it to pick waypoints.

SQUISH-E keeps a priority queue of the samples it still holds. A sample's priority is an upper bound on the
synchronized Euclidean distance (SED, see ``viewil_compress.sed``) that dropping it would cause, for it and for every
sample already dropped next to it: ``pi(P) + SED(P; predecessor, successor)``, where ``pi(P)`` is the largest
priority of a neighbour removed beside ``P``. Because SED errors add up linearly along a segment, that bound holds,
so SQUISH-E(mu) leaves every removed sample within ``mu`` of the time-interpolated polyline of the kept ones.

Two phases: while streaming, the queue's capacity ``beta`` (4, then ``floor(i / ratio) + 1`` after ``i`` samples)
caps what is held, dropping the lowest priority whenever the queue is full; afterwards, the lowest priority is dropped
while it is <= ``mu``. The cost is O(n log(n / ratio)): a binary heap (``heapq``) holds at most a constant factor
more entries than the queue, because stale entries are skipped when popped and purged when they outnumber live ones
(docs/decisions.md#squishe.implementation).

Forced samples (the endpoints, and in VIEW the first and last frame of every contact interval, i.e. grasp and
release) get infinite priority and are never dropped (docs/decisions.md#squishe.keep_contact_changes).
"""

from __future__ import annotations

import heapq
import math
import numbers
from typing import ClassVar

import numpy as np
from pydantic import Field

from view_core.arrays import as_array
from view_core.errors import ConfigError, ShapeError
from view_core.interfaces import Compressor
from view_core.model import Trajectory
from view_core.params import Params
from viewil_compress.sed import check_times

__all__ = ["SquishE", "squish_e", "contact_change_indices"]

_INF = math.inf


def _is_real(x: object) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _check_params(ratio: float, mu_m: float, owner: str) -> None:
    if not (_is_real(ratio) and math.isfinite(ratio) and ratio >= 1):
        raise ConfigError(f"{owner}.ratio: expected a finite number >= 1, got {ratio!r}", key="ratio")
    if not (_is_real(mu_m) and math.isfinite(mu_m) and mu_m >= 0):
        raise ConfigError(f"{owner}.mu_m: expected a finite number >= 0 (metres), got {mu_m!r}", key="mu_m")


def contact_change_indices(contact: np.ndarray) -> np.ndarray:
    """First and last sample of every run of ``True`` in ``contact`` (N,) bool -> (K,) int64, sorted, unique.

    These are the grasp and release frames of a demonstration. The first no-contact sample after every run that
    ends before the recording is kept too: it is where the hand lets go (the robot opens its gripper there), so
    without it a release is moved to wherever the compressed path next stops (the end of the person's retreat,
    with the object dropped from there), and the gap between two runs could be compressed away, merging two
    subtasks into one.
    """
    c = np.asarray(contact, dtype=bool).reshape(-1)
    if c.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    padded = np.concatenate([[False], c, [False]])
    edges = np.diff(padded.astype(np.int8))
    starts = np.flatnonzero(edges == 1)  # first contact sample of each run
    ends = np.flatnonzero(edges == -1) - 1  # last contact sample of each run
    gaps = ends[ends < c.shape[0] - 1] + 1  # the first free sample after each run, where the hand lets go
    return np.unique(np.concatenate([starts, ends, gaps])).astype(np.int64)


def squish_e(
    times_s: np.ndarray,
    positions_m: np.ndarray,
    *,
    ratio: float = 1.0,
    mu_m: float = 0.0,
    keep: np.ndarray | None = None,
) -> np.ndarray:
    """Indices of the samples SQUISH-E keeps: (K,) int64, strictly increasing, first and last sample included.

    times_s: (N,) seconds, strictly increasing; positions_m: (N, d) metres (d = 3 in VIEW);
    ratio: lambda >= 1, the least compression ratio (1 disables the capacity limit: SQUISH-E(mu));
    mu_m: the SED error bound, metres (0 disables the error-bound phase except for exactly redundant samples:
    SQUISH-E(lambda)); keep: indices that must survive whatever their error.

    The streaming counter is the number of samples read so far (1 for the first), so that with ratio = 1 the
    capacity always exceeds the queue and SQUISH-E(mu) drops nothing outside its error bound
    (docs/decisions.md#squishe.stream_counter). The capacity after
    n samples is beta = max(4, floor(n / ratio) + 1), so at most max(3, floor(n / ratio), 2 + F) samples are kept,
    F being the forced samples strictly inside the path; on generic data with mu = 0, exactly max(3, floor(n / ratio)).
    """
    _check_params(ratio, mu_m, "squish_e")
    t = check_times("squish_e.times_s", times_s)
    n = t.shape[0]
    p = as_array("squish_e.positions_m", positions_m, (n, None))
    forced = np.zeros(n, dtype=bool)
    if keep is not None:
        k = np.asarray(keep)
        if k.size and (k.dtype.kind not in "iu" or k.ndim != 1):
            raise ShapeError(f"squish_e.keep: expected (K,) integer indices, got {k.dtype} array of shape {k.shape}")
        if k.size and (k.min() < 0 or k.max() >= n):
            raise ShapeError(f"squish_e.keep: indices must lie in [0, {n - 1}], got {k.min()}..{k.max()}")
        forced[k.astype(np.int64)] = True
    if n <= 2:
        return np.arange(n, dtype=np.int64)
    forced[[0, n - 1]] = True
    return _SquishE(t.tolist(), [tuple(row) for row in p.tolist()], forced.tolist()).run(ratio, mu_m)


class _SquishE:
    """One run of the algorithm over plain Python floats: per-element numpy scalar arithmetic is far slower.

    See docs/decisions.md#squishe.implementation.
    """

    def __init__(self, times: list[float], points: list[tuple[float, ...]], forced: list[bool]) -> None:
        n = len(times)
        self.t = times
        self.p = points
        self.forced = forced
        self.pred = [-1] * n
        self.succ = [-1] * n
        self.pi = [0.0] * n  # largest priority of a neighbour removed beside each sample
        self.prio = [_INF] * n  # current priority; infinite while a neighbour is missing, or if forced
        self.alive = [False] * n
        self.size = 0  # samples in the queue
        self.finite = 0  # of which have a finite priority (removable)
        self.heap: list[tuple[float, int]] = []  # (priority, index); stale entries are skipped lazily

    def run(self, ratio: float, mu_m: float) -> np.ndarray:
        beta = 4
        for i in range(len(self.t)):
            if (i + 1) / ratio >= beta:
                beta += 1
            self.alive[i] = True
            self.size += 1
            if i > 0:
                self.succ[i - 1] = i
                self.pred[i] = i - 1
                self._adjust(i - 1)
            # ">=" and a loop rather than the published "== beta": when forced samples fill the queue it may overflow,
            # and it must shrink back as soon as there is something removable again
            # (docs/decisions.md#squishe.queue_overflow)
            while self.size >= beta and self._reduce(_INF):
                pass
        while self._reduce(mu_m):
            pass
        return np.flatnonzero(self.alive).astype(np.int64)

    def _sed(self, i: int, a: int, b: int) -> float:
        ta = self.t[a]
        r = (self.t[i] - ta) / (self.t[b] - ta)
        pa, pb = self.p[a], self.p[b]
        return math.dist(self.p[i], [xa + r * (xb - xa) for xa, xb in zip(pa, pb, strict=True)])

    def _adjust(self, j: int) -> None:
        """Recompute the priority of sample ``j`` from its neighbours (forced samples stay infinite)."""
        a, b = self.pred[j], self.succ[j]
        if self.forced[j] or a < 0 or b < 0:
            return
        new = self.pi[j] + self._sed(j, a, b)
        old = self.prio[j]
        if new == old:
            return
        if old == _INF:
            self.finite += 1
        self.prio[j] = new
        heapq.heappush(self.heap, (new, j))
        if len(self.heap) > 2 * self.finite + 16:
            self.heap = [(q, k) for q, k in self.heap if self.alive[k] and self.prio[k] == q]
            heapq.heapify(self.heap)

    def _reduce(self, limit: float) -> bool:
        """Remove the lowest-priority sample if its priority is <= ``limit``; False when there is none."""
        heap = self.heap
        while heap:
            q, j = heap[0]
            if self.alive[j] and self.prio[j] == q:
                break
            heapq.heappop(heap)
        else:
            return False
        if q > limit:
            return False
        heapq.heappop(heap)
        a, b = self.pred[j], self.succ[j]
        self.pi[a] = max(self.pi[a], q)
        self.pi[b] = max(self.pi[b], q)
        self.succ[a] = b
        self.pred[b] = a
        self.alive[j] = False
        self.size -= 1
        self.finite -= 1
        self._adjust(a)
        self._adjust(b)
        return True


class SquishEParams(Params):
    """``SquishE``'s parameters (why SQUISH-E(mu) at 2 cm: docs/decisions.md#squishe.mu_m)."""

    ratio: float = Field(1.0, ge=1, description="least compression ratio lambda (1: no count limit)")
    mu_m: float = Field(0.02, ge=0, description="SED error bound, m")
    keep_contact_changes: bool = Field(True, description="force the first and last frame of every contact interval")


class SquishE(Compressor):
    """SQUISH-E on the hand path, keeping the contact changes (grasp and release) as waypoints.

    The default, SQUISH-E(mu) with mu = 2 cm, keeps the corners and contact changes of VIEW's demonstrations and
    drops a few millimetres of tracking wiggle (docs/decisions.md#squishe.mu_m). Parameters: ``SquishEParams``.
    """

    Params: ClassVar[type[SquishEParams]] = SquishEParams
    params: SquishEParams

    def compress(self, trajectory: Trajectory) -> np.ndarray:
        """(K,) int64 kept sample indices of ``trajectory``, strictly increasing, endpoints included."""
        p = self.params
        keep = contact_change_indices(trajectory.contact) if p.keep_contact_changes else None
        return squish_e(trajectory.times_s, trajectory.positions_m, ratio=p.ratio, mu_m=p.mu_m, keep=keep)
