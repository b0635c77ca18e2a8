"""``check_optimizer``: the contract of ``view_core.interfaces.Optimizer`` on a 3-D box.

Rules: ``construct`` (``factory(bounds, seed=0, x0=x0)``); ``ask.x0_first`` (the first ask returns ``x0``);
``ask.bounds`` (every ask is a finite (d,) float64 point inside the bounds, with and without ``x0``);
``order.ask_twice``, ``order.tell_without_ask``, ``order.tell_other_point`` (each raises AskTellOrderError, and a
refused tell leaves the pending ask to be told); ``tell.non_finite`` (NaN and inf values are refused with a
ValueError); ``seed.sequence`` (a SeedSequence seed is accepted); ``determinism.seed`` (same seed and tells, same
asks, bit for bit); ``bounds.zero_width`` (an axis with lower == upper is held there); and the ``params.*`` rules.
The objective told is a smooth bowl, so every ask/tell pair is cheap on the checker's side.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from view_core.errors import AskTellOrderError
from view_core.model import Box
from view_core.testing.common import check_params, class_name, construct
from view_core.testing.results import CheckReport, Rules, Violation, ensure, expect_raises

__all__ = ["check_optimizer"]

BOUNDS = Box(lower=np.array([0.0, -1.0, 2.0]), upper=np.array([1.0, 1.0, 3.0]))
X0 = np.array([0.25, 0.5, 2.75])
_CENTRE = np.array([0.7, -0.3, 2.4])
#: how far outside the bounds an ask may stray (float rounding of a clip), in the bounds' units
_TOL = 1e-12


def _value(x: np.ndarray, bounds: Box) -> float:
    width = np.where(bounds.upper > bounds.lower, bounds.upper - bounds.lower, 1.0)
    return -float(np.sum(((np.asarray(x) - _CENTRE) / width) ** 2))


def _ask(opt: Any, bounds: Box, step: int) -> np.ndarray:
    try:
        x = opt.ask()
    except Exception as exc:
        raise Violation(f"ask {step + 1} raised {type(exc).__name__}: {exc}") from None
    ensure(
        isinstance(x, np.ndarray) and x.dtype == np.float64 and x.shape == (bounds.dim,),
        f"ask {step + 1} returned {x!r}, expected a ({bounds.dim},) float64 ndarray",
    )
    ensure(bool(np.all(np.isfinite(x))), f"ask {step + 1} returned a non-finite point {x.tolist()}")
    ensure(
        bool(bounds.contains(x, tol=_TOL)),
        f"ask {step + 1} returned {x.tolist()}, outside [{bounds.lower.tolist()}, {bounds.upper.tolist()}]",
    )
    return np.array(x, copy=True)


def _run(opt: Any, bounds: Box, steps: int) -> list[np.ndarray]:
    asks = []
    for step in range(steps):
        x = _ask(opt, bounds, step)
        try:
            opt.tell(x.copy(), _value(x, bounds))
        except Exception as exc:
            raise Violation(f"tell {step + 1} of the point just asked raised {type(exc).__name__}: {exc}") from None
        asks.append(x)
    return asks


def _other(x: np.ndarray, bounds: Box) -> np.ndarray:
    """A point inside the bounds that differs from ``x`` on every axis of non-zero width."""
    mid = (bounds.lower + bounds.upper) / 2
    quarter = (bounds.upper - bounds.lower) / 4
    return np.where(x < mid, x + quarter, x - quarter)


def check_optimizer(factory: Callable[..., Any], *, subject: str | None = None, seed: int = 0) -> CheckReport:
    """Check the optimizer ``factory(bounds, seed=..., x0=...)`` builds (a class, or a callable taking those)."""
    rules = Rules(subject or class_name(factory), "optimizers")
    opt = construct(rules, factory, BOUNDS, seed=seed, x0=X0.copy())
    if opt is None:
        return rules.report()
    check_params(rules, type(opt), "optimizers", BOUNDS, seed=seed, x0=X0.copy())

    def x0_first() -> None:
        x = _ask(opt, BOUNDS, 0)
        opt.tell(x.copy(), _value(x, BOUNDS))  # told first, so the main instance goes on whatever this finds
        ensure(
            bool(np.allclose(x, X0, rtol=0.0, atol=_TOL)), f"the first ask returned {x.tolist()}, not x0 {X0.tolist()}"
        )

    rules.check("ask.x0_first", x0_first)

    def in_bounds() -> None:
        _run(opt, BOUNDS, 10)
        _run(factory(BOUNDS, seed=seed + 1), BOUNDS, 10)

    rules.check("ask.bounds", in_bounds)

    def ask_twice() -> None:
        fresh = factory(BOUNDS, seed=seed, x0=X0.copy())
        _ask(fresh, BOUNDS, 0)
        expect_raises((AskTellOrderError,), fresh.ask, "a second ask() before tell()")

    rules.check("order.ask_twice", ask_twice)

    def tell_without_ask() -> None:
        fresh = factory(BOUNDS, seed=seed, x0=X0.copy())
        expect_raises((AskTellOrderError,), lambda: fresh.tell(X0.copy(), 0.0), "tell() before any ask()")

    rules.check("order.tell_without_ask", tell_without_ask)

    def tell_other() -> None:
        fresh = factory(BOUNDS, seed=seed, x0=X0.copy())
        x = _ask(fresh, BOUNDS, 0)
        other = _other(x, BOUNDS)
        expect_raises((AskTellOrderError,), lambda: fresh.tell(other, 0.0), f"tell({other.tolist()}) after ask() {x}")
        fresh.tell(x, _value(x, BOUNDS))

    rules.check("order.tell_other_point", tell_other)

    def non_finite() -> None:
        fresh = factory(BOUNDS, seed=seed, x0=X0.copy())
        x = _ask(fresh, BOUNDS, 0)
        for bad in (float("nan"), float("inf"), -float("inf")):
            expect_raises((ValueError,), partial(fresh.tell, x.copy(), bad), f"tell(x, {bad})")
        fresh.tell(x, _value(x, BOUNDS))

    rules.check("tell.non_finite", non_finite)
    rules.check(
        "seed.sequence", lambda: _run(factory(BOUNDS, seed=np.random.SeedSequence(seed), x0=X0.copy()), BOUNDS, 2)
    )

    def determinism() -> None:
        a = _run(factory(BOUNDS, seed=seed + 3, x0=X0.copy()), BOUNDS, 8)
        b = _run(factory(BOUNDS, seed=seed + 3, x0=X0.copy()), BOUNDS, 8)
        for i, (xa, xb) in enumerate(zip(a, b, strict=True)):
            ensure(np.array_equal(xa, xb), f"same seed and tells, ask {i + 1} differs: {xa.tolist()} vs {xb.tolist()}")

    rules.check("determinism.seed", determinism)

    def zero_width() -> None:
        flat = Box(lower=np.array([0.0, -1.0, 2.5]), upper=np.array([1.0, 1.0, 2.5]))
        for x in _run(factory(flat, seed=seed, x0=np.array([0.5, 0.0, 2.5])), flat, 6) + _run(
            factory(flat, seed=seed), flat, 6
        ):
            ensure(float(x[2]) == 2.5, f"the zero-width axis (2.5) was asked at {float(x[2])}")

    rules.check("bounds.zero_width", zero_width)
    return rules.report()
