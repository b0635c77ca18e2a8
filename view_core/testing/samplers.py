"""``check_sampler``: the contract of ``view_core.interfaces.Sampler``.

Rules: ``construct`` (``factory(seed=0)``); ``select.row`` (an int row of ``unvisited``, for U = 1 and U > 1);
``select.one_visited`` (works with V = 1, as the first grasp search step has it); ``seed.sequence`` (a
``numpy.random.SeedSequence`` seed is accepted, as explorers pass their children); ``determinism.seed`` (two
instances with the same seed pick the same rows through a whole search); ``input.unchanged``; and the shared
``params.*`` rules.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from view_core.testing.common import check_params, class_name, construct
from view_core.testing.results import CheckReport, Rules, Violation, ensure

__all__ = ["check_sampler"]


def _row(sampler: Any, unvisited: np.ndarray, visited: np.ndarray) -> int:
    u = unvisited.shape[0]
    try:
        row = sampler.select(unvisited.copy(), visited.copy())
    except Exception as exc:
        raise Violation(f"select(U={u}, V={visited.shape[0]}) raised {type(exc).__name__}: {exc}") from None
    ensure(
        isinstance(row, int | np.integer) and not isinstance(row, bool | np.bool_),
        f"select returned {row!r} ({type(row).__name__}), expected an int row",
    )
    ensure(0 <= int(row) < u, f"select returned row {int(row)}, outside [0, {u})")
    return int(row)


def _search(sampler: Any, candidates: np.ndarray, first: np.ndarray, steps: int) -> list[int]:
    """Rows picked while moving each pick from the unvisited set to the visited one, as the grasp search does."""
    unvisited = candidates.copy()
    visited = first.copy()
    picks = []
    for _ in range(steps):
        row = _row(sampler, unvisited, visited)
        picks.append(row)
        visited = np.vstack([visited, unvisited[row]])
        unvisited = np.delete(unvisited, row, axis=0)
    return picks


def check_sampler(factory: Callable[..., Any], *, subject: str | None = None, seed: int = 0) -> CheckReport:
    """Check the sampler ``factory(seed=...)`` builds (a class, or a callable taking the ``seed`` keyword)."""
    rules = Rules(subject or class_name(factory), "samplers")
    sampler = construct(rules, factory, seed=seed)
    if sampler is None:
        return rules.report()
    check_params(rules, type(sampler), "samplers", seed=seed)
    rng = np.random.default_rng(seed)
    candidates = rng.uniform([0.3, -0.2, 0.0], [0.7, 0.2, 0.3], (24, 3))
    visited = rng.uniform([0.3, -0.2, 0.0], [0.7, 0.2, 0.3], (3, 3))

    def row() -> None:
        _row(sampler, candidates, visited)
        ensure(_row(sampler, candidates[:1], visited) == 0, "with one candidate the row must be 0")

    rules.check("select.row", row)
    rules.check("select.one_visited", lambda: _row(sampler, candidates, visited[:1]))
    rules.check("seed.sequence", lambda: _row(factory(seed=np.random.SeedSequence(seed)), candidates, visited))

    def determinism() -> None:
        a = _search(factory(seed=seed + 7), candidates, visited[:1], 10)
        b = _search(factory(seed=seed + 7), candidates, visited[:1], 10)
        ensure(a == b, f"two instances with seed {seed + 7} picked {a} and {b}")

    rules.check("determinism.seed", determinism)

    def unchanged() -> None:
        u, v = candidates.copy(), visited.copy()
        factory(seed=seed).select(u, v)
        ensure(np.array_equal(u, candidates), "select changed its unvisited array")
        ensure(np.array_equal(v, visited), "select changed its visited array")

    rules.check("input.unchanged", unchanged)
    return rules.report()
