"""Small pieces every component of this package shares: the ask/tell order guard and int seeds.

The parameter and seed checks come from ``view_core.checks`` (re-exported here for the package's modules).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from view_core.checks import check_bool, check_int, check_real, seed_sequence
from view_core.errors import AskTellOrderError

__all__ = ["OrderGuard", "check_bool", "check_int", "check_real", "int_seed", "seed_sequence"]


def int_seed(seq: np.random.SeedSequence) -> int:
    """A 32-bit int drawn from ``seq``, for libraries that take ints or ``RandomState`` (scikit-learn, bayes_opt)."""
    return int(seq.generate_state(1, dtype=np.uint32)[0])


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
