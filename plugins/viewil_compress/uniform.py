"""Fixed-rate down-sampling: the baseline of the paper's compression ablation (5, 10 and 20 Hz).

It keeps the first sample, each sample at which the elapsed time reaches the next multiple of the period, and the
last sample (the demonstration's end, as the paper's "40 waypoints at 20 Hz" includes). Unlike SQUISH-E it forces
nothing else, not the contact changes: losing the grasp frame between two ticks is exactly the failure the
ablation exhibits (docs/decisions.md#uniform.forces_nothing).
"""

from __future__ import annotations

import math
import numbers
from typing import ClassVar

import numpy as np
from pydantic import Field

from view_core.errors import ConfigError
from view_core.interfaces import Compressor
from view_core.model import Trajectory
from view_core.params import Params
from viewil_compress.sed import check_times

__all__ = ["UniformRate", "uniform_rate"]


def uniform_rate(times_s: np.ndarray, *, rate_hz: float) -> np.ndarray:
    """Indices of the samples on a ``rate_hz`` grid: (K,) int64, strictly increasing, the first and last included.

    times_s: (N,) seconds, strictly increasing. A sample "reaches" tick k when its elapsed time is at least
    k / rate_hz minus half the median sample interval, so timestamp jitter of up to a quarter interval neither
    drops a tick nor takes the sample before it. After a kept sample the next tick is the first one it has not
    reached, so a gap in the recording skips the ticks it spans instead of keeping every sample after it
    (docs/decisions.md#uniform.tick_slack).
    """
    _check_rate(rate_hz, "uniform_rate")
    t = check_times("uniform_rate.times_s", times_s)
    n = t.shape[0]
    if n <= 1:
        return np.arange(n, dtype=np.int64)
    period = 1.0 / rate_hz
    slack = 0.5 * float(np.median(np.diff(t)))
    elapsed = (t - t[0]).tolist()
    kept = [0]
    tick = 1
    for i in range(1, n):
        if elapsed[i] >= tick * period - slack:
            kept.append(i)
            tick = math.floor((elapsed[i] + slack) / period) + 1
    if kept[-1] != n - 1:
        kept.append(n - 1)
    return np.asarray(kept, dtype=np.int64)


def _check_rate(rate_hz: float, owner: str) -> None:
    ok = isinstance(rate_hz, numbers.Real) and not isinstance(rate_hz, bool)
    if not (ok and math.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f"{owner}.rate_hz: expected a finite number > 0 (Hz), got {rate_hz!r}", key="rate_hz")


class UniformRateParams(Params):
    """``UniformRate``'s parameters (why 10 Hz: docs/decisions.md#uniform.rate_hz)."""

    rate_hz: float = Field(10.0, gt=0, description="sampling rate, Hz (the paper's sweep: 5, 10, 20)")


class UniformRate(Compressor):
    """Keep one sample per 1 / rate_hz seconds from the first, and the last (the ablation's fixed-rate prior).

    The default, 10 Hz, is the middle of the paper's 5/10/20 Hz sweep (every 2nd frame of a 20 Hz demonstration;
    docs/decisions.md#uniform.rate_hz). Parameters: ``UniformRateParams``.
    """

    Params: ClassVar[type[UniformRateParams]] = UniformRateParams
    params: UniformRateParams

    def compress(self, trajectory: Trajectory) -> np.ndarray:
        """(K,) int64 kept sample indices of ``trajectory``, strictly increasing, the first and last included."""
        return uniform_rate(trajectory.times_s, rate_hz=self.params.rate_hz)
