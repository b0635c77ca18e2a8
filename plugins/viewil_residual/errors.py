"""Errors of the residual plugins (candidates for ``view_core.errors``; see the package docstring)."""

from __future__ import annotations

from pathlib import Path

from view_core.errors import ViewilError

__all__ = ["NotFittedError", "ModelFileError"]


class NotFittedError(ViewilError, RuntimeError):
    """A residual was used (predict, save) before ``fit`` or ``load``."""


class ModelFileError(ViewilError, ValueError):
    """A residual model file exists but cannot be read as one; carries the file's ``path``."""

    def __init__(self, message: str, *, path: str | Path) -> None:
        super().__init__(message)
        self.path = Path(path)
