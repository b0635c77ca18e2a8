"""The project's exceptions, in one place.

Each also subclasses the built-in a caller would naturally catch, and carries the data needed to act on it:
a configuration error names its file and key, a plugin error its group and name, a model-file error its path.
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "ViewilError",
    "PluginError",
    "PluginNotFoundError",
    "PluginLoadError",
    "PluginInterfaceError",
    "DuplicatePluginError",
    "PluginContractError",
    "AskTellOrderError",
    "ShapeError",
    "ConfigError",
    "NotFittedError",
    "ModelFileError",
    "RecordingError",
    "RobotNotConnectedError",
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


class PluginContractError(ViewilError, TypeError):
    """A plugin broke its group's contract at run time (returned the wrong type or shape, skipped the base's
    ``__init__``); ``view_core.testing`` reports these per rule.
    """


class AskTellOrderError(ViewilError, RuntimeError):
    """ask()/tell() called out of order (tell without a pending ask, ask twice, ask after done)."""


class ShapeError(ViewilError, ValueError):
    """An array has the wrong shape, dtype or values; the message says expected vs. actual."""


class ConfigError(ViewilError, ValueError):
    """A configuration value, plugin parameter or campaign spec is invalid; names the file (``source``) and key."""

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None) -> None:
        super().__init__(message)
        self.source = source
        self.key = key


class NotFittedError(ViewilError, RuntimeError):
    """A learned component (a residual) was used before ``fit`` or ``load``."""


class ModelFileError(ViewilError, ValueError):
    """A model file exists but cannot be read as one; carries the file's ``path``."""

    def __init__(self, message: str, *, path: str | Path) -> None:
        super().__init__(message)
        self.path = Path(path)


class RecordingError(ViewilError, ValueError):
    """A recording is missing, corrupt or inconsistent; ``path`` is the offending file, ``frame`` its frame or None."""

    def __init__(self, message: str, *, path: str | Path, frame: int | None = None) -> None:
        where = f"{path}" if frame is None else f"{path} (frame {frame})"
        super().__init__(f"{where}: {message}")
        self.path = Path(path)
        self.frame = frame


class RobotNotConnectedError(ViewilError, RuntimeError):
    """A robot was used before connect() (or after close())."""
