"""Plugin parameters: each plugin declares them once, as a frozen pydantic model with units in the names.

A plugin class names its model in the class attribute ``Params`` (a subclass of ``Params`` below; the interfaces
default to ``NoParams``). The registry validates a plugin's keyword parameters against it when it creates the
plugin, and ``viewil campaign run`` validates every variant's parameters before the first trial, so a bad value
fails once, naming the plugin, the field and the value. ``viewil plugins list --json`` shows each model's JSON
schema (defaults, bounds, units in the names and descriptions).

Fields that name another plugin (an explorer's ``sampler``, ``local_optimizer``) are declared with ``plugin_field``
and their parameter table with ``plugin_params_field``, so the registry can validate the nested plugin too.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeVar, get_origin

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from view_core.errors import ConfigError

__all__ = [
    "Params",
    "NoParams",
    "plugin_field",
    "plugin_params_field",
    "nested_plugins",
    "parse_params",
    "describe_error",
]

P = TypeVar("P", bound="Params")


class Params(BaseModel):
    """Base of every plugin's parameter model: frozen, unknown keys refused, strict types, finite numbers.

    Strict: ``true`` is not a number, ``"5"`` not an int, and inf/NaN are refused, so a value that would silently
    mean something else fails where it is written.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _plain_values(cls, data: Any) -> Any:
        """Numpy scalars as the Python values they stand for, and lists (TOML arrays) for tuple fields as tuples."""
        if not isinstance(data, dict):
            return data
        out = {}
        for key, value in data.items():
            if isinstance(value, np.generic) and not isinstance(value, np.str_ | np.bytes_):
                value = value.item()
            info = cls.model_fields.get(key)
            if info is not None and isinstance(value, list) and get_origin(info.annotation) is tuple:
                value = tuple(value)
            out[key] = value
        return out

    @classmethod
    def parse(cls: type[P], owner: object, values: Mapping[str, Any]) -> P:
        """``values`` validated for ``owner`` (a plugin instance or a name); ConfigError naming the field."""
        name = owner if isinstance(owner, str) else type(owner).__name__
        return parse_params(name, cls, values)


class NoParams(Params):
    """A plugin that takes no parameters."""


def plugin_field(group: str, default: str, description: str) -> Any:
    """A field naming a plugin of ``group`` ("samplers", "optimizers", ...), validated through the registry."""
    return Field(default, description=description, json_schema_extra={"plugin_group": group})


def plugin_params_field(of: str, description: str) -> Any:
    """A field holding the parameters of the plugin named by field ``of`` (None: that plugin's defaults)."""
    return Field(None, description=description, json_schema_extra={"plugin_params_of": of})


def nested_plugins(model: type[Params], values: Params) -> list[tuple[str, str, str, dict[str, Any] | None]]:
    """(field, group, name, params or None) for each plugin that ``values`` names through a ``plugin_field``."""
    groups: dict[str, str] = {}
    params_of: dict[str, str] = {}
    for name, info in model.model_fields.items():
        extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
        if "plugin_group" in extra:
            groups[name] = str(extra["plugin_group"])
        if "plugin_params_of" in extra:
            params_of[str(extra["plugin_params_of"])] = name
    out = []
    for field, group in groups.items():
        params = getattr(values, params_of[field]) if field in params_of else None
        out.append((field, group, str(getattr(values, field)), None if params is None else dict(params)))
    return out


def describe_error(exc: ValidationError, values: Mapping[str, Any], fields: Any = ()) -> tuple[str, str]:
    """(field, "expected ..., got VALUE") for the first problem pydantic found.

    A model-level check has no location; its message starts with the field it is about (one of ``fields``).
    """
    first = exc.errors()[0]
    msg = str(first["msg"]).removeprefix("Value error, ")
    if not first["loc"]:
        head = msg.split(" ", 1)[0]
        return (head if head in fields else "(parameters)"), msg
    loc = ".".join(str(p) for p in first["loc"])
    top = str(first["loc"][0])
    if first["type"] == "extra_forbidden":
        return loc, "unknown parameter"
    got = values[top] if top in values else first.get("input")
    return loc, f"{msg}, got {got!r}"


def parse_params(owner: str, model: type[P], values: Mapping[str, Any], *, source: str | None = None) -> P:
    """Validate ``values`` against ``model``; ConfigError ``"owner.field: expected ..., got VALUE"`` otherwise."""
    try:
        return model.model_validate(dict(values))
    except ValidationError as exc:
        field, problem = describe_error(exc, values, model.model_fields)
        if problem == "unknown parameter":
            accepted = ", ".join(model.model_fields) or "none"
            problem = f"unknown parameter; {owner} accepts {accepted}"
        raise ConfigError(f"{owner}.{field}: {problem}", key=field.split(".")[0], source=source) from exc
