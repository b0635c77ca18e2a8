"""Shared array validators whose messages say what was expected and what arrived."""

from __future__ import annotations

from typing import Any

import numpy as np

from view_core.errors import ShapeError

__all__ = ["as_array", "check_finite"]


def as_array(
    name: str,
    value: Any,
    shape: tuple[int | None, ...],
    *,
    dtype: type | np.dtype = np.float64,
    finite: bool = True,
) -> np.ndarray:
    """Convert ``value`` to a read-only array of ``dtype`` and check its shape.

    ``shape`` uses ``None`` for a free dimension: ``(None, 3)`` is "N x 3".
    """
    try:
        arr = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name}: cannot convert to {np.dtype(dtype).name} array: {exc}") from exc
    expected = "(" + ", ".join("N" if d is None else str(d) for d in shape) + ")"
    if arr.ndim != len(shape) or any(d is not None and d != a for d, a in zip(shape, arr.shape, strict=False)):
        raise ShapeError(f"{name}: expected shape {expected}, got {arr.shape}")
    if finite and arr.dtype.kind == "f":
        check_finite(name, arr)
    arr.setflags(write=False)
    return arr


def check_finite(name: str, arr: np.ndarray) -> None:
    """Raise naming the first non-finite entry of ``arr``."""
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ShapeError(f"{name}: non-finite value {arr[idx]!r} at index {idx}")
