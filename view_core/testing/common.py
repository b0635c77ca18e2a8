"""Rules every plugin group shares: construction and the parameter model (``view_core.params``).

``params.model``: ``Params`` is a frozen ``view_core.params.Params`` subclass that refuses unknown keys (or the
plugin declares none: a duck-typed plugin, whose constructor's keywords the registry checks instead);
``params.defaults``: its defaults validate; ``params.constructor``: every field is a constructor keyword with a
default and every constructor keyword other than the group's context (``interfaces.CONTEXT``) is a field, so each
parameter can be set through the registry; ``params.explicit_defaults``: the plugin constructs from its defaults
passed explicitly, as a campaign spec that spells them out would.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from pydantic import ValidationError

from view_core.errors import PluginLoadError
from view_core.interfaces import CONTEXT
from view_core.params import Params, describe_error
from view_core.testing.results import Rules, Violation, ensure

__all__ = ["construct", "params_model", "check_params", "class_name"]


def class_name(factory: Callable[..., Any]) -> str:
    """A readable name for a class, partial or function used as a factory."""
    target = getattr(factory, "func", factory)  # functools.partial
    return str(getattr(target, "__qualname__", None) or getattr(target, "__name__", None) or repr(target))


def params_model(cls: type) -> type[Params] | None:
    """The class's ``Params`` when it is a ``view_core.params.Params`` subclass, else None."""
    model = getattr(cls, "Params", None)
    return model if isinstance(model, type) and issubclass(model, Params) else None


def construct(rules: Rules, factory: Callable[..., Any], *args: Any, **kwargs: Any) -> Any | None:
    """Rule ``construct``: ``factory(*args, **kwargs)`` builds the plugin; returns it, or None when it raised.

    A plugin that raises ``PluginLoadError`` here needs an optional package that is not installed (it imports it
    when built, so the rest of viewil works without it): the rule is skipped with that error, which says what to
    install, and the checks that need an instance are not run.
    """
    built: list[Any] = []
    try:
        rules.check("construct", lambda: built.append(factory(*args, **kwargs)), reraise=(PluginLoadError,))
    except PluginLoadError as exc:
        rules.skip("construct", f"not checked: {exc}")
    return built[0] if built else None


def check_params(rules: Rules, cls: type, group: str, *args: Any, **context: Any) -> type[Params] | None:
    """The ``params.*`` rules for plugin class ``cls``; ``cls(*args, **context, **defaults)`` is tried last."""
    name = cls.__name__
    declared = getattr(cls, "Params", None)
    if declared is None:
        for rule in ("params.model", "params.defaults", "params.constructor", "params.explicit_defaults"):
            rules.skip(rule, f"{name} declares no Params model; the registry checks its constructor keywords instead")
        return None

    def model_ok() -> None:
        ensure(
            isinstance(declared, type) and issubclass(declared, Params),
            f"{name}.Params is {declared!r}, not a subclass of view_core.params.Params",
        )
        assert isinstance(declared, type) and issubclass(declared, Params)
        config = declared.model_config
        ensure(
            config.get("frozen") is True and config.get("extra") == "forbid" and config.get("strict") is True,
            f"{name}.Params overrides model_config ({dict(config)!r}); it must stay frozen, strict and refuse "
            "unknown keys",
        )

    if not rules.check("params.model", model_ok):
        for rule in ("params.defaults", "params.constructor", "params.explicit_defaults"):
            rules.skip(rule, "params.model failed")
        return None
    model = params_model(cls)
    assert model is not None
    defaults: list[Params] = []

    def defaults_ok() -> None:
        try:
            defaults.append(model())
        except ValidationError as exc:
            field, problem = describe_error(exc, {})
            raise Violation(f"{name}.Params() does not validate: {field}: {problem}") from None

    rules.check("params.defaults", defaults_ok)
    rules.check("params.constructor", lambda: _constructor_matches(cls, model, CONTEXT.get(group, ())))
    if not defaults:
        rules.skip("params.explicit_defaults", "params.defaults failed")
        return model
    values = defaults[0].model_dump()
    rules.check("params.explicit_defaults", lambda: cls(*args, **context, **values))
    return model


def _constructor_matches(cls: type, model: type[Params], context: tuple[str, ...]) -> None:
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):  # no readable signature: nothing to compare
        return
    params = list(sig.parameters.values())
    var_kw = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params)
    keywords = {
        p.name: p
        for p in params
        if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY) and p.name not in context
    }
    fields = list(model.model_fields)
    name = cls.__name__
    missing = [f for f in fields if f not in keywords and not var_kw]
    ensure(
        not missing,
        f"{name}.Params field(s) {', '.join(missing)} are not constructor keywords: the registry would pass them "
        "and the constructor refuse them",
    )
    undeclared = [k for k in keywords if k not in fields]
    ensure(
        not undeclared,
        f"constructor keyword(s) {', '.join(undeclared)} of {name} are not fields of {name}.Params "
        f"({model.__name__}): the registry refuses them, so they cannot be set",
    )
    required = [k for k, p in keywords.items() if p.default is inspect.Parameter.empty]
    ensure(
        not required,
        f"constructor keyword(s) {', '.join(required)} of {name} have no default: Registry.create passes only the "
        "parameters a user gave",
    )
