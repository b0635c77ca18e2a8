"""Argument types shared by the ``viewil`` sub-commands: strict, bounded integers and finite numbers."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = ["int_arg", "real_arg"]


def int_arg(low: int, high: int) -> Callable[[str], int]:
    """An argparse type: a plain integer in [low, high] ("5", not "5.0", "1e3" or "true")."""

    def parse(text: str) -> int:
        try:
            value = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer in [{low}, {high}], got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected an integer in [{low}, {high}], got {value}")
        return value

    parse.__name__ = "integer"  # argparse names the type in "invalid integer value"
    return parse


def real_arg(low: float, high: float) -> Callable[[str], float]:
    """An argparse type: a finite number in [low, high] (not inf, nan or "1e400")."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number in [{low}, {high}], got {text!r}") from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f"expected a finite number in [{low}, {high}], got {text!r}")
        return value

    parse.__name__ = "number"
    return parse
