"""Seeding and parameter checks for the WHIRL explorer (errors name the field, expected vs. actual)."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from view_core.errors import SpecError
from view_core.interfaces import Seed

__all__ = ["as_seed_sequence", "positive_int", "real_in"]


def as_seed_sequence(owner: str, seed: Seed) -> np.random.SeedSequence:
    """A fresh SeedSequence for ``seed``; a passed SeedSequence is copied, so spawning never changes the caller's."""
    if isinstance(seed, np.random.SeedSequence):
        return np.random.SeedSequence(
            entropy=seed.entropy,
            spawn_key=seed.spawn_key,
            pool_size=seed.pool_size,
            n_children_spawned=seed.n_children_spawned,
        )
    if isinstance(seed, numbers.Integral) and not isinstance(seed, bool) and int(seed) >= 0:
        return np.random.SeedSequence(int(seed))
    raise SpecError(f"{owner}.seed: expected a non-negative int or numpy SeedSequence, got {seed!r}", key="seed")


def positive_int(owner: str, name: str, value: Any, *, low: int = 1, high: int | None = None) -> int:
    """``value`` as an int in [low, high]; SpecError naming the field otherwise."""
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool) and int(value) >= low
    if ok and high is not None:
        ok = int(value) <= high
    if not ok:
        span = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise SpecError(f"{owner}.{name}: expected an int {span}, got {value!r}", key=name)
    return int(value)


def real_in(owner: str, name: str, value: Any, *, low: float, high: float = math.inf, strict: bool = False) -> float:
    """``value`` as a finite float in [low, high] (low excluded when ``strict``); SpecError otherwise."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(float(value))
    if ok:
        v = float(value)
        ok = (v > low if strict else v >= low) and v <= high
    if not ok:
        lo = f"{'>' if strict else '>='} {low}"
        span = lo if math.isinf(high) else f"{lo} and <= {high}"
        raise SpecError(f"{owner}.{name}: expected a finite number {span}, got {value!r}", key=name)
    return float(value)
