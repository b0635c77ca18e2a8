"""Plugin discovery through entry points, owned by one Registry object.

Built-in plugins are registered in viewil's own ``pyproject.toml`` exactly as a third party registers theirs, under
the groups ``viewil.<family>`` (see ``view_core.interfaces.GROUPS``). Discovery happens once per registry; a plugin
is imported and validated when first loaded, and a plugin that fails to import is reported, never fatal to others.
"""

from __future__ import annotations

import difflib
import importlib.metadata as md
import inspect
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from view_core.errors import (
    DuplicatePluginError,
    PluginError,
    PluginInterfaceError,
    PluginLoadError,
    PluginNotFoundError,
)
from view_core.interfaces import GROUPS

__all__ = ["Registry", "PluginInfo", "group_name"]

PREFIX = "viewil."


def group_name(family: str) -> str:
    """'compressors' -> 'viewil.compressors'."""
    return family if family.startswith(PREFIX) else PREFIX + family


@dataclass(frozen=True)
class PluginInfo:
    family: str
    name: str
    value: str
    distribution: str


def _abstract_names(interface: type) -> set[str]:
    return set(getattr(interface, "__abstractmethods__", set()))


class Registry:
    """Lists, loads and validates plugins.

    ``entry_points`` is injectable for tests; by default it is ``importlib.metadata.entry_points``.
    """

    def __init__(self, entry_points: Callable[..., Iterable[md.EntryPoint]] | None = None) -> None:
        self._entry_points = entry_points or md.entry_points
        self._found: dict[str, dict[str, list[tuple[md.EntryPoint, str]]]] | None = None
        self._loaded: dict[tuple[str, str], Any] = {}
        self._errors: dict[tuple[str, str], PluginError] = {}

    # discovery ---------------------------------------------------------------------------------------------------
    def _discover(self) -> dict[str, dict[str, list[tuple[md.EntryPoint, str]]]]:
        if self._found is None:
            found: dict[str, dict[str, list[tuple[md.EntryPoint, str]]]] = {f: {} for f in GROUPS}
            for family in GROUPS:
                seen: set[tuple[str, str]] = set()
                for ep in self._entry_points(group=group_name(family)):
                    dist = getattr(getattr(ep, "dist", None), "name", None) or "?"
                    # the same entry point seen twice (e.g. an editable install's two metadata copies) is one plugin
                    if (ep.name, ep.value) in seen:
                        continue
                    seen.add((ep.name, ep.value))
                    found[family].setdefault(ep.name, []).append((ep, dist))
            self._found = found
        return self._found

    def families(self) -> list[str]:
        return list(GROUPS)

    def _check_family(self, family: str) -> str:
        family = family.removeprefix(PREFIX)
        if family not in GROUPS:
            close = difflib.get_close_matches(family, GROUPS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise PluginNotFoundError(
                f"unknown plugin family {family!r}{hint} available: {', '.join(GROUPS)}",
                group=family,
                name="",
                available=list(GROUPS),
            )
        return family

    def names(self, family: str) -> list[str]:
        """Every registered name in the family, loadable or not, sorted."""
        return sorted(self._discover()[self._check_family(family)])

    def info(self, family: str) -> list[PluginInfo]:
        family = self._check_family(family)
        return [
            PluginInfo(family, name, ep.value, dist)
            for name, eps in sorted(self._discover()[family].items())
            for ep, dist in eps
        ]

    # loading -----------------------------------------------------------------------------------------------------
    def load(self, family: str, name: str) -> Any:
        """The validated plugin class registered as ``name``; raises a PluginError naming what is available."""
        family = self._check_family(family)
        key = (family, name)
        if key in self._loaded:
            return self._loaded[key]
        if key in self._errors:
            raise self._errors[key]
        entries = self._discover()[family].get(name)
        available = self.names(family)
        if not entries:
            close = difflib.get_close_matches(name, available, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise PluginNotFoundError(
                f"unknown {family[:-1] if family.endswith('s') else family} {name!r}{hint} "
                f"available: {', '.join(available) or '(none)'}",
                group=family,
                name=name,
                available=available,
            )
        try:
            if len(entries) > 1:
                where = ", ".join(f"{ep.value} ({dist})" for ep, dist in entries)
                raise DuplicatePluginError(
                    f"{family} plugin {name!r} is registered more than once: {where}",
                    group=family,
                    name=name,
                    available=available,
                )
            ep, dist = entries[0]
            try:
                obj = ep.load()
            except Exception as exc:  # a broken third-party plugin must not break the others
                raise PluginLoadError(
                    f"{family} plugin {name!r} ({ep.value}, from {dist}) failed to import: {type(exc).__name__}: {exc}",
                    group=family,
                    name=name,
                    available=available,
                ) from exc
            self._validate(family, name, obj, available)
        except PluginError as err:
            self._errors[key] = err
            raise
        self._loaded[key] = obj
        return obj

    def _validate(self, family: str, name: str, obj: Any, available: list[str]) -> None:
        interface = GROUPS[family]
        if not inspect.isclass(obj):
            raise PluginInterfaceError(
                f"{family} plugin {name!r} must be a class implementing {interface.__name__}, got {type(obj).__name__}",
                group=family,
                name=name,
                available=available,
            )
        if issubclass(obj, interface):
            missing = sorted(getattr(obj, "__abstractmethods__", set()))
        else:
            missing = sorted(m for m in _abstract_names(interface) if getattr(obj, m, None) is None)
        if missing:
            raise PluginInterfaceError(
                f"{family} plugin {name!r} ({obj.__module__}.{obj.__qualname__}) does not implement "
                f"{interface.__name__}: missing {', '.join(missing)}",
                group=family,
                name=name,
                available=available,
            )

    def create(self, family: str, name: str, /, *args: Any, **kwargs: Any) -> Any:
        """Load ``name`` and construct it; a parameter its constructor does not take is reported with its name."""
        cls = self.load(family, name)
        try:
            inspect.signature(cls).bind(*args, **kwargs)
        except TypeError as exc:
            raise PluginInterfaceError(
                f"{family} plugin {name!r}: bad parameters {sorted(kwargs)}: {exc}",
                group=family,
                name=name,
                available=self.names(family),
            ) from exc
        return cls(*args, **kwargs)

    def broken(self) -> dict[str, dict[str, str]]:
        """Family -> name -> error, after trying to load every registered plugin."""
        out: dict[str, dict[str, str]] = {}
        for family in GROUPS:
            for name in self.names(family):
                try:
                    self.load(family, name)
                except PluginError as err:
                    out.setdefault(family, {})[name] = str(err)
        return out

    def report(self) -> dict[str, Any]:
        """A JSON-ready summary: every family's loadable names and the broken ones with their errors."""
        broken = self.broken()
        return {
            "plugins": {f: [n for n in self.names(f) if n not in broken.get(f, {})] for f in GROUPS},
            "broken": broken,
        }
