"""Plugin discovery through entry points, owned by one Registry object.

Built-in plugins are registered in viewil's own ``pyproject.toml`` exactly as a third party registers theirs, under
the groups ``viewil.<family>`` (see ``view_core.interfaces.GROUPS``). Discovery happens once per registry; a plugin
is imported and validated when first loaded, and a plugin that fails to import is reported, never fatal to others.
"""

from __future__ import annotations

import difflib
import importlib.metadata as md
import inspect
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar, overload

from view_core.errors import (
    ConfigError,
    DuplicatePluginError,
    PluginError,
    PluginInterfaceError,
    PluginLoadError,
    PluginNotFoundError,
)
from view_core.interfaces import CONTEXT, GROUPS
from view_core.params import Params, nested_plugins, parse_params

__all__ = ["Registry", "PluginInfo", "group_name", "family_of"]

PREFIX = "viewil."
T = TypeVar("T")

#: a plugin that fails to import for want of one of these modules gets an install hint: the extra that brings it
INSTALL_HINTS = {
    "torch": "viewil[residual]",
    "pybullet": "viewil[sim]",
    "pybullet_data": "viewil[sim]",
    "bayes_opt": "viewil[explore]",
    "sklearn": "viewil[explore]",
    "scipy": "viewil[explore]",
    "ray": "viewil[ray]",
    "zenoh": "viewil[host]",
    "rtde_control": "viewil[ur]",
    "rtde_receive": "viewil[ur]",
    "pyrealsense2": "viewil[realsense]",
    "cv2": "viewil[vision]",
    "mediapipe": "viewil[mediapipe]",
}


def family_of(group: type | str) -> str:
    """The family name of a group given as an interface (``Explorer``) or a name ("explorers", "viewil.explorers")."""
    if isinstance(group, str):
        return group.removeprefix(PREFIX)
    for family, interface in GROUPS.items():
        if group is interface:
            return family
    raise PluginNotFoundError(
        f"{getattr(group, '__name__', group)!r} is not a plugin interface; expected one of "
        f"{', '.join(i.__name__ for i in GROUPS.values())}",
        group=str(group),
        name="",
        available=list(GROUPS),
    )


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

    def _check_family(self, group: type | str) -> str:
        family = family_of(group)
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

    def names(self, family: type | str) -> list[str]:
        """Every registered name in the family, loadable or not, sorted."""
        return sorted(self._discover()[self._check_family(family)])

    def info(self, family: type | str) -> list[PluginInfo]:
        family = self._check_family(family)
        return [
            PluginInfo(family, name, ep.value, dist)
            for name, eps in sorted(self._discover()[family].items())
            for ep, dist in eps
        ]

    # loading -----------------------------------------------------------------------------------------------------
    def load(self, family: type | str, name: str) -> Any:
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
                missing = getattr(exc, "name", None) if isinstance(exc, ModuleNotFoundError) else None
                root = str(missing).split(".")[0] if missing else ""
                hint = f"; install it with: pip install '{INSTALL_HINTS[root]}'" if root in INSTALL_HINTS else ""
                raise PluginLoadError(
                    f"{family} plugin {name!r} ({ep.value}, from {dist}) failed to import: {type(exc).__name__}: "
                    f"{exc}{hint}",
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

    # parameters --------------------------------------------------------------------------------------------------
    def params_model(self, family: type | str, name: str) -> type[Params] | None:
        """The plugin's parameter model (its ``Params``), or None for a duck-typed plugin that declares none."""
        model = getattr(self.load(family, name), "Params", None)
        return model if isinstance(model, type) and issubclass(model, Params) else None

    def validate(
        self, family: type | str, name: str, params: Mapping[str, Any] | None = None, *, where: str = ""
    ) -> Params | None:
        """Check ``params`` for plugin ``name`` (and every plugin they name, recursively) without creating anything.

        Raises ConfigError naming ``where`` (e.g. "variants.view.explorer_params"), the plugin, the field and the
        value. Returns the validated model (None for a plugin without one, whose parameter names are checked
        against its constructor instead).
        """
        fam = self._check_family(family)
        values = dict(params or {})
        owner = f"{where + ': ' if where else ''}{fam[:-1]} {name!r}"
        cls = self.load(fam, name)
        model = self.params_model(fam, name)
        if model is None:
            self._check_signature(fam, name, cls, values, owner)
            return None
        parsed = parse_params(owner, model, values)
        for field, group, nested, nested_params in nested_plugins(model, parsed):
            sub = f"{where + '.' if where else ''}{field}"
            try:
                self.validate(group, nested, nested_params, where=sub)
            except PluginNotFoundError as exc:
                raise ConfigError(f"{owner}.{field}: {exc}", key=field) from exc
        return parsed

    def _check_signature(self, family: str, name: str, cls: Any, values: dict[str, Any], owner: str) -> None:
        try:
            sig = inspect.signature(cls)
        except (TypeError, ValueError):  # a class whose signature cannot be read: leave it to construction
            return
        if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values()):
            return
        unknown = sorted(k for k in values if k not in sig.parameters)
        if unknown:
            accepted = [p for p in sig.parameters if p not in CONTEXT[family]]
            raise ConfigError(
                f"{owner} has no parameter {', '.join(unknown)}; it accepts {', '.join(accepted) or 'none'}",
                key=unknown[0],
            )

    @overload
    def create(self, family: type[T], name: str, /, *args: Any, **kwargs: Any) -> T: ...

    @overload
    def create(self, family: str, name: str, /, *args: Any, **kwargs: Any) -> Any: ...

    def create(self, family: type | str, name: str, /, *args: Any, **kwargs: Any) -> Any:
        """Load ``name`` and construct it, validating its parameters first.

        ``args`` and the keywords in ``CONTEXT[family]`` (problem, registry, seed, bounds, x0) are passed as they
        are; every other keyword is a parameter, checked against the plugin's ``Params`` model, so a bad value is
        reported with the plugin, the field and the value before anything is built.
        """
        fam = self._check_family(family)
        cls = self.load(fam, name)
        params = {k: v for k, v in kwargs.items() if k not in CONTEXT[fam]}
        self.validate(fam, name, params)
        try:
            inspect.signature(cls).bind(*args, **kwargs)
        except TypeError as exc:
            raise PluginInterfaceError(
                f"{fam} plugin {name!r}: bad arguments {sorted(kwargs)}: {exc}",
                group=fam,
                name=name,
                available=self.names(fam),
            ) from exc
        except ValueError:  # no readable signature: let the constructor decide
            pass
        return cls(*args, **kwargs)

    def schema(self, family: type | str, name: str) -> dict[str, Any]:
        """The plugin's parameters as a JSON schema (defaults, bounds, descriptions); {} without a model."""
        model = self.params_model(family, name)
        return model.model_json_schema() if model is not None else {}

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

    def report(self, *, schemas: bool = False) -> dict[str, Any]:
        """A JSON-ready summary: every family's loadable names and the broken ones with their errors; with
        ``schemas``, also ``params``: family -> name -> the JSON schema of its parameters.
        """
        broken = self.broken()
        loadable = {f: [n for n in self.names(f) if n not in broken.get(f, {})] for f in GROUPS}
        out: dict[str, Any] = {"plugins": loadable, "broken": broken}
        if schemas:
            out["params"] = {f: {n: self.schema(f, n) for n in names} for f, names in loadable.items()}
        return out
