"""``check_compressor``: the contract of ``view_core.interfaces.Compressor`` on synthetic trajectories.

Rules: ``construct``; ``indices.contract`` (a (K,) int64 array, strictly increasing, every index in [0, N));
``indices.first`` (sample 0 kept); ``determinism.repeat`` (the same input twice gives the same indices);
``determinism.fresh`` (two fresh instances agree); ``input.unchanged`` (the trajectory's arrays are left as they
were); and the shared ``params.*`` rules. Each runs on every trajectory of ``synthetic.synthetic_trajectories``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from view_core.model import Trajectory
from view_core.testing.common import check_params, class_name, construct
from view_core.testing.results import CheckReport, Rules, Violation, ensure
from view_core.testing.synthetic import synthetic_trajectories

__all__ = ["check_compressor"]

_FIELDS = ("times_s", "positions_m", "contact", "gripper")


def _compress(compressor: Any, name: str, trajectory: Trajectory) -> Any:
    try:
        return compressor.compress(trajectory)
    except Exception as exc:
        raise Violation(f"{name}: compress raised {type(exc).__name__}: {exc}") from None


def _snapshot(trajectory: Trajectory) -> dict[str, tuple[np.ndarray, bool]]:
    return {f: (np.array(getattr(trajectory, f), copy=True), getattr(trajectory, f).flags.writeable) for f in _FIELDS}


def check_compressor(factory: Callable[[], Any], *, subject: str | None = None, seed: int = 0) -> CheckReport:
    """Check the compressor ``factory()`` builds (a class, or any zero-argument callable returning one)."""
    rules = Rules(subject or class_name(factory), "compressors")
    compressor = construct(rules, factory)
    if compressor is None:
        return rules.report()
    check_params(rules, type(compressor), "compressors")
    trajectories = synthetic_trajectories(seed)
    outputs: dict[str, np.ndarray] = {}

    def contract() -> None:
        for name, traj in trajectories.items():
            out = _compress(compressor, name, traj)
            ensure(
                isinstance(out, np.ndarray) and out.dtype == np.int64 and out.ndim == 1,
                f"{name}: expected a 1-D int64 ndarray, got {_what(out)}",
            )
            n = len(traj)
            ensure(out.size > 0, f"{name}: no sample kept")
            ensure(bool(np.all(np.diff(out) > 0)), f"{name}: indices are not strictly increasing: {_head(out)}")
            ensure(
                bool(np.all((out >= 0) & (out < n))),
                f"{name}: indices outside [0, {n}): {_head(out[(out < 0) | (out >= n)])}",
            )
            outputs[name] = out.copy()

    rules.check("indices.contract", contract)

    def first() -> None:
        for name, traj in trajectories.items():
            out = np.asarray(outputs[name] if name in outputs else _compress(compressor, name, traj))
            ensure(out.size > 0 and int(out.reshape(-1)[0]) == 0, f"{name}: sample 0 not kept: {_head(out)}")

    rules.check("indices.first", first)

    def repeat() -> None:
        for name, traj in trajectories.items():
            a = np.asarray(_compress(compressor, name, traj))
            b = np.asarray(_compress(compressor, name, traj))
            ensure(np.array_equal(a, b), f"{name}: the same trajectory twice gave {_head(a)} then {_head(b)}")

    rules.check("determinism.repeat", repeat)

    def fresh() -> None:
        for name, traj in trajectories.items():
            a = np.asarray(_compress(factory(), name, traj))
            b = np.asarray(_compress(factory(), name, traj))
            ensure(np.array_equal(a, b), f"{name}: two fresh instances gave {_head(a)} and {_head(b)}")

    rules.check("determinism.fresh", fresh)

    def unchanged() -> None:
        for name in trajectories:
            traj = synthetic_trajectories(seed)[name]
            before = _snapshot(traj)
            _compress(factory(), name, traj)
            for f, (values, writeable) in before.items():
                now = getattr(traj, f)
                ensure(now.flags.writeable == writeable, f"{name}: compress made Trajectory.{f} writeable")
                ensure(
                    now.shape == values.shape and np.array_equal(now, values),
                    f"{name}: compress changed Trajectory.{f}",
                )

    rules.check("input.unchanged", unchanged)
    return rules.report()


def _what(out: Any) -> str:
    if isinstance(out, np.ndarray):
        return f"ndarray of {out.dtype} with shape {out.shape}"
    return type(out).__name__


def _head(a: Any, n: int = 12) -> str:
    items = np.asarray(a).reshape(-1).tolist()
    return str(items[:n])[:-1] + (", ...]" if len(items) > n else "]")
