"""Parameter and seed checks shared by plugins: errors name the owner and field, with expected vs. actual.

Plugins never import each other, so what several of them validate the same way lives here, in the core.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from view_core.errors import ConfigError

__all__ = ["Seed", "check_bool", "check_int", "check_real", "int_seed", "seed_sequence"]

#: what every stochastic component takes as its seed
Seed = int | np.random.SeedSequence


def int_seed(seq: np.random.SeedSequence) -> int:
    """A 32-bit int drawn from ``seq``, for libraries that take ints or ``RandomState`` (scikit-learn, bayes_opt)."""
    return int(seq.generate_state(1, dtype=np.uint32)[0])


def seed_sequence(seed: Seed, *, owner: str = "") -> np.random.SeedSequence:
    """A fresh SeedSequence for ``seed``.

    A passed SeedSequence is copied (entropy, spawn key and children already spawned), so spawning from the result
    never changes the caller's object, never repeats a child the caller already took, and the same seed always
    gives the same children.
    """
    if isinstance(seed, np.random.SeedSequence):
        return np.random.SeedSequence(
            entropy=seed.entropy,
            spawn_key=seed.spawn_key,
            pool_size=seed.pool_size,
            n_children_spawned=seed.n_children_spawned,
        )
    if isinstance(seed, numbers.Integral) and not isinstance(seed, bool) and int(seed) >= 0:
        return np.random.SeedSequence(int(seed))
    field = f"{owner}.seed" if owner else "seed"
    raise ConfigError(f"{field}: expected a non-negative int or numpy SeedSequence, got {seed!r}", key="seed")


def check_real(
    owner: str, name: str, value: Any, *, low: float | None = None, high: float = math.inf, strict: bool = False
) -> float:
    """``value`` as a finite float in [low, high] (low excluded when ``strict``); ConfigError naming the field."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(float(value))
    if ok:
        v = float(value)
        ok = (low is None or (v > low if strict else v >= low)) and v <= high
    if not ok:
        parts = [] if low is None else [f"{'>' if strict else '>='} {low}"]
        parts += [] if math.isinf(high) else [f"<= {high}"]
        bound = (" " + " and ".join(parts)) if parts else ""
        raise ConfigError(f"{owner}.{name}: expected a finite number{bound}, got {value!r}", key=name)
    return float(value)


def check_int(owner: str, name: str, value: Any, *, low: int, high: int | None = None) -> int:
    """``value`` as an int in [low, high]; ConfigError naming the field otherwise."""
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool) and int(value) >= low
    if ok and high is not None:
        ok = int(value) <= high
    if not ok:
        span = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ConfigError(f"{owner}.{name}: expected an int {span}, got {value!r}", key=name)
    return int(value)


def check_bool(owner: str, name: str, value: Any) -> bool:
    """``value`` as a bool; ConfigError naming the field otherwise (``bool("false")`` would silently be True)."""
    if not isinstance(value, bool | np.bool_):
        raise ConfigError(f"{owner}.{name}: expected true or false, got {value!r}", key=name)
    return bool(value)
