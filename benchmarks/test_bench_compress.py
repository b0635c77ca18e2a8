"""Timing of SQUISH-E on long paths (pytest-benchmark); the tests check correctness, this only measures."""

from __future__ import annotations

import numpy as np
import pytest
from viewil_compress import squish_e


def random_walk(n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    times_s = np.cumsum(rng.uniform(0.04, 0.06, n))
    positions_m = np.cumsum(rng.normal(scale=0.01, size=(n, 3)), axis=0)
    return times_s, positions_m


@pytest.mark.parametrize(("ratio", "mu_m"), [(1.0, 0.02), (10.0, 0.0)], ids=["error-bound", "ratio"])
def test_squish_e_10k(benchmark, ratio: float, mu_m: float) -> None:
    t, p = random_walk(10_000)
    kept = benchmark(squish_e, t, p, ratio=ratio, mu_m=mu_m)
    assert kept[0] == 0 and kept[-1] == 9_999
