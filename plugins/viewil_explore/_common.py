"""Small pieces every component of this package shares: seeding, the ask/tell order guard, parameter checks."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from view_core.errors import AskTellOrderError, SpecError
from view_core.interfaces import Seed

__all__ = ["OrderGuard", "check_int", "check_real", "int_seed", "seed_sequence"]


def seed_sequence(seed: Seed) -> np.random.SeedSequence:
    """A fresh SeedSequence for ``seed``.

    A passed SeedSequence is copied (entropy, spawn key and children already spawned), so spawning here never
    changes the caller's object, never repeats a child the caller already took, and the same seed always gives the
    same children.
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
    raise SpecError(f"seed: expected a non-negative int or numpy SeedSequence, got {seed!r}", key="seed")


def int_seed(seq: np.random.SeedSequence) -> int:
    """A 32-bit int drawn from ``seq``, for libraries that take ints or ``RandomState`` (scikit-learn, bayes_opt)."""
    return int(seq.generate_state(1, dtype=np.uint32)[0])


def check_real(owner: str, name: str, value: Any, *, low: float | None = None, strict: bool = False) -> float:
    """``value`` as a finite float >= ``low`` (> ``low`` when ``strict``); SpecError naming the field otherwise."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(float(value))
    if ok and low is not None:
        ok = float(value) > low if strict else float(value) >= low
    if not ok:
        bound = "" if low is None else f" {'>' if strict else '>='} {low}"
        raise SpecError(f"{owner}.{name}: expected a finite number{bound}, got {value!r}", key=name)
    return float(value)


def check_int(owner: str, name: str, value: Any, *, low: int) -> int:
    """``value`` as an int >= ``low``; SpecError naming the field otherwise."""
    if not (isinstance(value, numbers.Integral) and not isinstance(value, bool) and int(value) >= low):
        raise SpecError(f"{owner}.{name}: expected an int >= {low}, got {value!r}", key=name)
    return int(value)


class OrderGuard:
    """Enforces ask -> tell -> ask: holds the pending item between them.

    ``owner`` names the component in the messages (pyribs style: "tell() was called without calling ask()").
    """

    def __init__(self, owner: str) -> None:
        self._owner = owner
        self._pending: Any = None

    @property
    def pending(self) -> Any:
        return self._pending

    def asked(self, item: Any) -> Any:
        """Record ``item`` as the pending ask; raises if one is already pending."""
        if self._pending is not None:
            raise AskTellOrderError(
                f"{self._owner}: ask() was called twice without tell(); tell() the result of the pending ask first"
            )
        self._pending = item
        return item

    def check_ask(self) -> None:
        """Raise if an ask is pending (call before computing a new one, so a refused ask changes no state)."""
        if self._pending is not None:
            raise AskTellOrderError(
                f"{self._owner}: ask() was called twice without tell(); tell() the result of the pending ask first"
            )

    def told(self) -> Any:
        """Clear and return the pending item; raises if there is none."""
        if self._pending is None:
            raise AskTellOrderError(f"{self._owner}: tell() was called without calling ask()")
        item, self._pending = self._pending, None
        return item

    def check_tell(self) -> Any:
        """The pending item, without clearing it; raises if there is none."""
        if self._pending is None:
            raise AskTellOrderError(f"{self._owner}: tell() was called without calling ask()")
        return self._pending

    def mismatch(self, what: str, expected: Any, got: Any) -> AskTellOrderError:
        """The error for a tell about something other than the pending ask."""
        return AskTellOrderError(
            f"{self._owner}: tell() got a {what} other than the one the pending ask() returned: "
            f"expected {expected}, got {got}"
        )
