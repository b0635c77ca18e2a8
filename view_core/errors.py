"""The project's exceptions.

Each also subclasses the built-in a caller would naturally catch, and carries the data needed to act on it.
"""

from __future__ import annotations

__all__ = [
    "ViewilError",
    "PluginError",
    "PluginNotFoundError",
    "PluginLoadError",
    "PluginInterfaceError",
    "DuplicatePluginError",
    "AskTellOrderError",
    "ShapeError",
    "SpecError",
    "RobotNotConnectedError",
    "RobotTimeoutError",
    "RobotFaultError",
]


class ViewilError(Exception):
    """Base of every viewil error."""


class PluginError(ViewilError, LookupError):
    """A plugin could not be found, loaded or validated."""

    def __init__(self, message: str, *, group: str, name: str, available: list[str] | None = None) -> None:
        super().__init__(message)
        self.group = group
        self.name = name
        self.available = list(available or [])


class PluginNotFoundError(PluginError):
    """No plugin of that name is registered in the group."""


class PluginLoadError(PluginError):
    """The plugin's entry point raised while importing."""


class PluginInterfaceError(PluginError, TypeError):
    """The loaded object does not implement the group's interface."""


class DuplicatePluginError(PluginError):
    """Two distributions register the same name in one group."""


class AskTellOrderError(ViewilError, RuntimeError):
    """ask()/tell() called out of order (tell without a pending ask, or ask twice)."""


class ShapeError(ViewilError, ValueError):
    """An array has the wrong shape, dtype or values; the message says expected vs. actual."""


class SpecError(ViewilError, ValueError):
    """A configuration or campaign spec is invalid; names the file and key."""

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None) -> None:
        super().__init__(message)
        self.source = source
        self.key = key


class RobotNotConnectedError(ViewilError, RuntimeError):
    """A robot was used before connect() (or after close())."""


class RobotTimeoutError(ViewilError, TimeoutError):
    """A robot did not answer in time."""


class RobotFaultError(ViewilError, ConnectionError):
    """A robot reported a fault (protective stop, lost link, ...)."""
