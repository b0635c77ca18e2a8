"""``benchmarks/task_row_bo.py``: the task rows' optimizer on a cone, with the physics taken out."""

from __future__ import annotations

from types import ModuleType

import pytest
from viewil_explore.params import SplitParams

from view_core.registry import Registry


@pytest.fixture(scope="module")
def bench(load_benchmark) -> ModuleType:
    return load_benchmark("task_row_bo")


def _asks(bench: ModuleType, **kw: float) -> int:
    params = SplitParams().task_optimizer_settings()
    args = {"seed": 3, "sigma_m": 0.15, "freeze_m": 0.025, "budget": 40} | kw
    return bench.asks_to_freeze(Registry(), "bo", params, **args)


def test_a_start_within_freeze_m_is_one_ask(bench: ModuleType) -> None:
    assert _asks(bench, sigma_m=0.0) == 1


def test_the_paper_arms_row_optimizer_reaches_the_apex_and_repeats(bench: ModuleType) -> None:
    first = _asks(bench)
    assert 1 < first < 40  # off by 15 cm per axis, it needs a search, and finds it within the budget
    assert _asks(bench) == first


def test_a_looser_freeze_never_needs_more_asks(bench: ModuleType) -> None:
    # the asks do not depend on the tolerance, only where the count stops
    assert _asks(bench, freeze_m=0.05) <= _asks(bench, freeze_m=0.025)
