"""Argument types shared by the ``viewil`` sub-commands: strict, bounded integers and finite numbers; plugin
parameters given as a JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from typing import Any

from view_core.errors import ConfigError

__all__ = ["int_arg", "real_arg", "plugin_params"]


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


def plugin_params(option: str, text: str | None) -> dict[str, Any]:
    """The JSON object given to ``option`` as a dict ({} when not given); ConfigError naming the option otherwise."""
    if text is None:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{option}: not JSON ({exc}): {text!r}", key=option) from exc
    if not isinstance(value, dict):
        raise ConfigError(f"{option}: expected a JSON object of parameters, got {text!r}", key=option)
    return value
