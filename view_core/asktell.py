"""The ask -> tell order, enforced in one place for every component that speaks it.

Optimizers, explorers and the explorers' inner searches all follow the same rule: ``ask()`` returns the next thing
to try and holds it pending; the matching ``tell(...)`` reports what happened there and clears it. A second ask
before the tell, a tell without an ask, or a tell about something else raises ``AskTellOrderError`` before any
state changes (pyribs' scheduler: "tell() was called without calling ask()"). Components implement ``_ask`` and
``_tell``; the public ``ask``/``tell`` of the interfaces call them.

The pending item lives in the instance's ``__dict__`` under one private name, so a plugin that forgets to call a
base ``__init__`` still gets the order rules.
"""

from __future__ import annotations

from typing import Any

from view_core.errors import AskTellOrderError

__all__ = ["AskTell"]

_PENDING = "_asktell_pending"


class AskTell:
    """Mixin holding the pending ask and raising on every order violation."""

    @property
    def pending(self) -> Any:
        """What the pending ask returned, or None when no ask is pending."""
        return self.__dict__.get(_PENDING)

    def _order_owner(self) -> str:
        return type(self).__name__

    def _begin_ask(self) -> None:
        """Raise if an ask is pending (call before computing a new one, so a refused ask changes no state)."""
        if self.__dict__.get(_PENDING) is not None:
            raise AskTellOrderError(
                f"{self._order_owner()}: ask() was called twice without tell(); tell() the result of the pending "
                "ask first"
            )

    def _hold(self, item: Any) -> Any:
        """Record ``item`` (not None) as the pending ask and return it."""
        self._begin_ask()
        self.__dict__[_PENDING] = item
        return item

    def _peek_told(self) -> Any:
        """The pending item, without clearing it; raises if there is none (check a tell's argument before taking)."""
        item = self.__dict__.get(_PENDING)
        if item is None:
            raise AskTellOrderError(f"{self._order_owner()}: tell() was called without calling ask()")
        return item

    def _take_told(self) -> Any:
        """Clear and return the pending item; raises if there is none."""
        item = self._peek_told()
        self.__dict__[_PENDING] = None
        return item

    def _mismatch(self, what: str, expected: Any, got: Any) -> AskTellOrderError:
        """The error for a tell about something other than the pending ask."""
        return AskTellOrderError(
            f"{self._order_owner()}: tell() got a {what} other than the one the pending ask() returned: "
            f"expected {expected}, got {got}"
        )
