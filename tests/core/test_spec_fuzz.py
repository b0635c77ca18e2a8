"""A fuzz of the campaign spec parser: TOML values of the wrong type, sign, size and finiteness for every field.

Each example takes a valid spec, puts one drawn value at one field (campaign table, base, axes, variants, residual,
report, limits) and runs ``parse_spec`` and ``check_plugins``. An oracle written from the spec format, not from the
parser, says whether the value is valid there. Targets: 0 tracebacks (only ConfigError), 0 accepted invalid specs,
and valid values accepted. Derandomized, so the same examples run every time.
"""

from __future__ import annotations

import copy
import datetime
import functools
import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from plugin_fakes import fake_registry_all

from view_core.campaign import parse_spec
from view_core.campaign.spec import check_plugins
from view_core.errors import ConfigError

FUZZ = settings(
    max_examples=300,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
REGISTRY = fake_registry_all()
SEED_MAX = 2**63 - 1

VALID: dict[str, Any] = {
    "campaign": {"name": "fz", "seed": 3, "trials": 2, "timeout_s": 60.0, "retries": 1, "seed_by": ["task"]},
    "base": {
        "robot": "fake-world",
        "compressor": "keep-every-k",
        "explorer": "fake",
        "noise_model": "gaussian",
        "budget": 20,
        "object_noise_std_m": 0.01,
        "robot_params": {"chain": False},
        "compressor_params": {"stride_samples": 5},
        "explorer_params": {"patience": 2},
        "reward_unit": "px",
    },
    "axes": {"task": ["pick", "push"], "noise_std_m": [0.05, 0.15]},
    "variants": {"a": {"label": "A"}, "b": {"explorer_params": {"patience": 3}}, "r": {"use_residual": True}},
    "residual": {"plugin": "fake", "params": {"scale": 2.0}, "train_trials": 4, "train_variant": "a", "seed": 1},
    "report": {"x": "noise_std_m", "facet": "task", "compare": ["a", "r"], "title": "Fuzz"},
    "limits": {"trials": 100, "total_trials": 10_000, "budget": 500, "timeout_s": 3600.0, "retries": 5},
}
CELLS_X_VARIANTS = 2 * 2 * 3  # of VALID, for the limit on the total


# TOML -----------------------------------------------------------------------------------------------------------------
def quoted(text: str) -> str:
    """A TOML basic string: quote, backslash and control characters escaped, everything else as it is."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml(value: Any) -> str:
    """``value`` as a TOML value (inline tables, quoted keys)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return quoted(value)
    if isinstance(value, datetime.date | datetime.time):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{quoted(str(k))} = {toml(v)}" for k, v in value.items()) + "}"


def document(spec: dict[str, Any]) -> str:
    return "\n".join(f"{quoted(k)} = {toml(v)}" for k, v in spec.items()) + "\n"


def outcome(spec: dict[str, Any]) -> ConfigError | None:
    """None when the spec is accepted, its ConfigError otherwise; any other exception fails the test."""
    try:
        check_plugins(parse_spec(document(spec), source="fuzz.toml"), REGISTRY)
    except ConfigError as exc:
        assert str(exc).startswith("fuzz.toml"), str(exc)
        return exc
    return None


# values ---------------------------------------------------------------------------------------------------------------
TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)
SCALARS = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.integers(min_value=-(2**80), max_value=2**80),
    st.floats(allow_nan=True, allow_infinity=True),
    TEXT,
    st.datetimes(),
    st.dates(),
    st.times(),
)
ANY = st.recursive(
    SCALARS, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(TEXT, inner, max_size=3), max_leaves=5
)


def is_int(v: Any, low: int, high: int) -> bool:
    return type(v) is int and low <= v <= high


def is_num(v: Any, low: float, high: float, *, open_low: bool = False) -> bool:
    if type(v) not in (int, float) or not math.isfinite(v):
        return False
    return (v > low if open_low else v >= low) and v <= high


def is_str(v: Any, low: int, high: int) -> bool:
    return type(v) is str and low <= len(v) <= high


SLUG = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def is_slug(v: Any) -> bool:
    return is_str(v, 1, 64) and SLUG.fullmatch(v) is not None


def in_set(*choices: Any) -> Callable[[Any], bool]:
    return lambda v: type(v) is str and v in choices


def axis_values(valid_one: Callable[[Any], bool], norm: Callable[[Any], Any]) -> Callable[[Any], bool]:
    """A valid axis: a non-empty list of valid values, distinct once validated (0 and 0.0 are one value)."""

    def ok(v: Any) -> bool:
        if type(v) is not list or not v or not all(valid_one(x) for x in v):
            return False
        return len({json.dumps(norm(x), sort_keys=True) for x in v}) == len(v)

    return ok


def as_float(x: Any) -> float:
    return float(x) + 0.0


def residual_path_ok(v: Any) -> bool:
    return type(v) is str and len(v) <= 4096 and (v == "" or Path(v).is_file())


def params_table(key: str, valid_value: Callable[[Any], bool]) -> Callable[[Any], bool]:
    """A plugin table holding at most ``key`` (the fakes' parameter), with a valid value."""
    return lambda v: type(v) is dict and set(v) <= {key} and all(valid_value(x) for x in v.values())


def trials_ok(v: Any) -> bool:
    return is_int(v, 1, 100) and v * CELLS_X_VARIANTS + 4 <= 10_000


NUMBER_EDGES = [0, -1, 1, 0.0, -0.0, -1e-9, 1e-300, 2**31, 2**63 - 1, 2**63, -(2**63), 1e9, 1e300, math.inf]
NUMBER_EDGES += [-math.inf, math.nan, True, False, "5", "", [], {}, [1], datetime.date(2024, 1, 1)]

#: (place, validity oracle, extra values worth trying there)
FIELDS: list[tuple[tuple[str, ...], Callable[[Any], bool], list[Any]]] = [
    (("campaign", "name"), is_slug, ["../../x", "a/b", "x" * 65, "t\n", ".hidden", "ok-name.1", "é"]),
    (("campaign", "description"), lambda v: is_str(v, 0, 10_000), ["x" * 10_001]),
    (("campaign", "seed"), lambda v: is_int(v, 0, SEED_MAX), []),
    (("campaign", "trials"), trials_ok, [100, 101, 1000, 10**6, 10**7]),
    (("campaign", "timeout_s"), lambda v: is_num(v, 0, 3600, open_low=True), [3600, 3600.5, 86_400]),
    (("campaign", "retries"), lambda v: is_int(v, 0, 5), [5, 6, 100, 101]),
    (
        ("campaign", "seed_by"),
        lambda v: type(v) is list and all(x in ("task", "noise_std_m") for x in v) and len(set(v)) == len(v),
        [["task", "task"], ["noise_std_m", "task"], ["budget"], "task", [1]],
    ),
    (("base", "robot"), in_set("fake-world"), ["needs-a-missing-module", "fake-worl", ""]),
    (("base", "compressor"), in_set("keep-every-k"), ["keep-every", ""]),
    (("base", "explorer"), in_set("fake"), ["view", ""]),
    (("base", "noise_model"), in_set("none", "gaussian", "tanh"), ["Gaussian", "tanh "]),
    (("base", "reward_unit"), in_set("px", "m"), ["mm"]),
    (("base", "object_noise_std_m"), lambda v: is_num(v, 0, 10), [10, 10.0, 10.000001, 11]),
    (("base", "budget"), lambda v: is_int(v, 1, 500), [500, 501, 10**6, 10**6 + 1]),
    (("base", "residual_path"), residual_path_ok, ["", "/nonexistent/model", "."]),
    (("base", "robot_params"), params_table("chain", lambda x: type(x) is bool), [{"chain": 1}, {"chian": True}]),
    (
        ("base", "compressor_params"),
        params_table("stride_samples", lambda x: is_int(x, 1, 2**80)),
        [{"stride_samples": 0}, {"stride_samples": 1.0}, {"stride_samples": True}],
    ),
    (
        ("base", "explorer_params"),
        params_table("patience", lambda x: is_int(x, 1, 2**80)),
        [{"patience": 0}, {"patience": "3"}, {"patiense": 3}],
    ),
    (
        ("axes", "task"),
        axis_values(in_set("pick", "push", "move"), str),
        [["pick", "pick"], [], ["move"], ["pick", "push", "move"], "pick"],
    ),
    (
        ("axes", "noise_std_m"),
        axis_values(lambda x: is_num(x, 0, 10), as_float),
        [[0, 0.0], [0.0, -0.0], [True], [math.inf], [math.nan], [-0.1], [0.1, "0.2"], [[0.1]], [0.1, 0.2, 0.3]],
    ),
    (("axes", "budget"), axis_values(lambda x: is_int(x, 1, 500), int), [[1, 1], [20.0], [0], [501], [100, 200]]),
    (("variants", "a", "label"), lambda v: is_str(v, 1, 200), ["", "x" * 201, "Arm A"]),
    (("variants", "a", "use_residual"), lambda v: type(v) is bool, [1, "true"]),
    (("variants", "b", "noise_model"), in_set("none", "gaussian", "tanh"), []),
    (("variants", "b", "budget"), lambda v: is_int(v, 1, 500), [501]),
    (("variants", "b", "task"), lambda v: False, ["pick"]),  # an axis: never set in a variant
    (("residual", "plugin"), in_set("fake"), ["mlp", ""]),
    (("residual", "params"), params_table("scale", lambda x: is_num(x, 0, math.inf, open_low=True)), [{"scale": 0}]),
    (("residual", "train_trials"), lambda v: is_int(v, 1, 10_000 - 2 * CELLS_X_VARIANTS), [9976, 9977, 10**8]),
    (("residual", "train_variant"), in_set("a", "b", "r"), ["c", ""]),
    (("residual", "seed"), lambda v: is_int(v, 0, SEED_MAX), []),
    (("report", "x"), in_set("task", "noise_std_m"), ["budget", ""]),
    (("report", "facet"), in_set("task", "noise_std_m", "variant"), ["budget"]),
    (
        ("report", "compare"),
        lambda v: type(v) is list and len(v) == 2 and all(x in ("a", "b", "r") for x in v) and v[0] != v[1],
        [["a", "a"], ["a"], ["a", "b", "r"], ["b", "r"], ["a", "c"]],
    ),
    (("report", "title"), lambda v: is_str(v, 1, 200), ["", "x" * 201]),
    (("limits", "trials"), lambda v: is_int(v, 2, 10**6), [1, 2, 10**6, 10**6 + 1]),
    (("limits", "total_trials"), lambda v: is_int(v, 2 * CELLS_X_VARIANTS + 4, 10**8), [27, 28, 10**8 + 1]),
    (("limits", "budget"), lambda v: is_int(v, 20, 10**6), [19, 20, 10**6 + 1]),
    (("limits", "timeout_s"), lambda v: is_num(v, 60, 30 * 86_400), [59.9, 60, 30 * 86_400 + 1]),
    (("limits", "retries"), lambda v: is_int(v, 1, 100), [0, 1, 101]),
]


def with_value(place: tuple[str, ...], value: Any) -> dict[str, Any]:
    spec = copy.deepcopy(VALID)
    table = spec
    for key in place[:-1]:
        table = table[key]
    table[place[-1]] = value
    if place[0] == "axes":
        spec["base"].pop(place[1], None)  # an axis is set in [axes] only
    return spec


def drawn(extra: list[Any]) -> st.SearchStrategy[Any]:
    return st.one_of(st.sampled_from(NUMBER_EDGES + extra), ANY, st.lists(ANY, max_size=4))


@functools.cache
def valid_is_accepted() -> bool:
    return outcome(VALID) is None


def test_the_valid_spec_is_accepted():
    assert valid_is_accepted()


@settings(FUZZ, max_examples=400)
@given(st.data())
def test_an_invalid_value_at_any_field_is_refused_with_a_config_error(data):
    place, valid, extra = data.draw(st.sampled_from(FIELDS), label="field")
    value = data.draw(drawn(extra).filter(lambda v: not valid(v)), label="value")
    assert valid_is_accepted()  # refusing everything would pass the rest
    err = outcome(with_value(place, value))
    assert err is not None, f"accepted {'.'.join(place)} = {value!r}"


@FUZZ
@given(st.data())
def test_a_valid_value_at_any_field_is_accepted(data):
    place, valid, extra = data.draw(st.sampled_from(FIELDS), label="field")
    value = data.draw(drawn(extra).filter(valid), label="value")
    err = outcome(with_value(place, value))
    assert err is None, f"refused {'.'.join(place)} = {value!r}: {err}"


TABLES = {
    (): ("campaign", "base", "axes", "variants", "residual", "report", "limits"),
    ("campaign",): tuple(VALID["campaign"]) + ("description",),
    ("base",): (*VALID["base"], "task", "noise_std_m", "residual", "residual_path"),
    ("variants", "a"): ("label", "use_residual", *VALID["base"], "task", "noise_std_m", "residual", "residual_path"),
    ("residual",): tuple(VALID["residual"]),
    ("report",): tuple(VALID["report"]),
    ("limits",): tuple(VALID["limits"]),
}


@FUZZ
@given(st.sampled_from(sorted(TABLES)), TEXT, ANY)
def test_an_unknown_key_in_any_table_is_refused(table, key, value):
    if key in TABLES[table]:
        return
    assert valid_is_accepted()
    err = outcome(with_value((*table, key), value))
    assert err is not None and err.key is not None


@FUZZ
@given(TEXT)
def test_a_variant_name_is_a_slug(name):
    spec = copy.deepcopy(VALID)
    spec["variants"][name] = {}
    err = outcome(spec)
    assert (err is None) == is_slug(name), (name, err)


def _set_in_valid(place: tuple[str, ...]) -> bool:
    table: Any = VALID
    for key in place:
        if not isinstance(table, dict) or key not in table:
            return False
        table = table[key]
    return True


@pytest.mark.parametrize("place", [p for p, _, _ in FIELDS if _set_in_valid(p)], ids=lambda p: ".".join(p))
def test_the_oracle_accepts_every_value_of_the_valid_spec(place):
    value: Any = VALID
    for key in place:
        value = value[key]
    oracle = next(v for p, v, _ in FIELDS if p == place)
    assert oracle(value), place
