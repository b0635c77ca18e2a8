"""Campaign specs: a TOML file naming a base configuration, variants, grid axes, trials per cell and a seed scheme.

A spec is validated completely before anything runs: unknown keys, wrong types, non-finite or out-of-range numbers,
the size of the grid (counted, never expanded) and every value ``LearnConfig`` would refuse (``parse_spec``), then
every plugin the trials will create, loaded and its parameter values checked against its ``Params`` model, nested
plugins included, and every residual model file (``check_plugins``, which ``viewil campaign run`` calls before the
first trial); problems are reported with the file, the key and what was expected.

Values are strict: ``true`` is not a number, ``"5"`` and ``1e9`` are not integers, ``inf`` and ``nan`` are refused,
dates and times are refused everywhere, seeds are in [0, 2**63 - 1].

Format (every table but ``[campaign]`` and ``[variants]`` is optional)::

    [campaign]
    name = "noise"            # also the default run folder: runs/<name>/
    seed = 2024               # the campaign seed every trial seed is derived from
    trials = 50               # trials per cell (variant x axis values)
    timeout_s = 1800          # per-trial wall-clock limit
    retries = 2               # extra attempts, on another actor, before a trial is recorded failed
    seed_by = ["task"]        # axes the trial seed depends on (default: all axes; never the variant)

    [base]                    # LearnConfig fields shared by every variant
    noise_model = "gaussian"

    [axes]                    # LearnConfig field -> values; the grid is their cartesian product
    task = ["pick", "push", "move"]
    noise_std_m = [0.05, 0.15]

    [variants.view]           # name -> LearnConfig overrides (``*_params`` tables merge one level deep)
    explorer = "view"
    [variants.prior]
    explorer = "prior"
    label = "prior replay"    # reserved: the name shown in reports

    [residual]                # the residual study's training stage (see view_core.campaign.residual)
    plugin = "mlp"
    train_trials = 50
    train_variant = "view"
    fits = 1                  # independent residuals, each on its own train_trials; trial i uses fit i % fits
    # and variants that set ``use_residual = true`` (reserved) are evaluated with the trained model

    [report]
    x = "noise_std_m"         # an axis drawn as the x axis of line plots (default: grouped bars)
    facet = "task"            # the axis bars are grouped by / learning curves are split by
    compare = ["view", "view-residual"]   # baseline, treatment: report the percentage change in rollouts

    [limits]                  # safety bounds, shown with their defaults; raise one deliberately to go past it
    trials = 1000             # trials per cell                       (at most 1,000,000)
    total_trials = 100000     # trials in the campaign, both stages   (at most 100,000,000)
    budget = 1000             # rollouts per trial                    (at most 1,000,000)
    timeout_s = 86400         # per-trial timeout, seconds            (at most 30 days)
    retries = 10              # extra attempts per trial              (at most 100)

``[limits]`` changes what is accepted, never a result: it is left out of the spec digest, and a spec without it
has the same stored form and digest as before the table existed.

Seed scheme: the trial seed depends on the campaign seed, the stage, the ``seed_by`` axis values and the trial index,
never on the variant, so every arm of a study sees the same scene and the same distorted prior for the same trial.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import itertools
import json
import math
import re
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from view_core.config import MAX_BUDGET, MAX_NAME_CHARS, LearnConfig
from view_core.errors import ConfigError, PluginError
from view_core.registry import Registry

__all__ = [
    "CampaignMeta",
    "ResidualStage",
    "ReportSpec",
    "SpecLimits",
    "CampaignSpec",
    "load_spec",
    "parse_spec",
    "check_plugins",
    "MAX_SEED",
    "MAX_TRIALS_PER_CELL",
    "MAX_TOTAL_TRIALS",
    "MAX_TIMEOUT_S",
    "MAX_RETRIES",
    "MAX_SPEC_BYTES",
]

#: variant keys that are not LearnConfig fields
RESERVED_VARIANT_KEYS = ("label", "use_residual")
#: the largest campaign or residual seed (the results database stores seeds as signed 64-bit integers)
MAX_SEED = 2**63 - 1
#: hard ceilings of ``[limits]`` (a limit cannot be raised past these)
MAX_TRIALS_PER_CELL = 1_000_000
MAX_TOTAL_TRIALS = 100_000_000
MAX_TIMEOUT_S = 30 * 86_400.0
#: the most independent residual fits a study may ask for
MAX_FITS = 100
MAX_RETRIES = 100
#: the largest spec file read
MAX_SPEC_BYTES = 16 * 2**20
#: campaign and variant names become folder names and trial keys
MAX_SLUG_CHARS = 64
#: labels and titles shown in reports; descriptions
MAX_LABEL_CHARS = 200
MAX_TEXT_CHARS = 10_000
#: tables and arrays nested deeper than this are refused (no field needs more than a few levels)
MAX_DEPTH = 16

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
_FIELDS = tuple(LearnConfig.model_fields)
#: the LearnConfig fields that name a plugin, its parameters or its model file, or decide which plugins are created
_PLUGIN_FIELDS = frozenset(
    {
        "robot",
        "robot_params",
        "compressor",
        "compressor_params",
        "explorer",
        "explorer_params",
        "residual",
        "residual_path",
        "hand_detector",
        "hand_detector_params",
        "object_detector",
        "object_detector_params",
        "extraction_params",
        "prior",
        "video",
    }
)


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)


class CampaignMeta(_Strict):
    name: str = Field(min_length=1, max_length=MAX_SLUG_CHARS, description="a short slug: letters, digits, '_.-'")
    description: str = Field("", max_length=MAX_TEXT_CHARS)
    seed: int = Field(0, ge=0, le=MAX_SEED)
    trials: int = Field(50, ge=1, le=MAX_TRIALS_PER_CELL, description="trials per cell")
    timeout_s: float = Field(1800.0, gt=0, le=MAX_TIMEOUT_S, description="per-trial wall-clock limit, seconds")
    retries: int = Field(2, ge=0, le=MAX_RETRIES, description="extra attempts before a trial is recorded failed")
    seed_by: list[str] | None = Field(None, description="axes the trial seed depends on; default all axes")


class ResidualStage(_Strict):
    plugin: str = Field("mlp", min_length=1, max_length=MAX_NAME_CHARS)
    params: dict[str, Any] = Field(default_factory=dict)
    train_trials: int = Field(
        50, ge=1, le=MAX_TOTAL_TRIALS, description="training trials in total, spread over the grid's cells"
    )
    train_variant: str = Field(min_length=1, max_length=MAX_SLUG_CHARS)
    seed: int = Field(
        0, ge=0, le=MAX_SEED, description="the residual's own training seed (mixed with the campaign seed)"
    )
    fits: int = Field(
        1,
        ge=1,
        le=MAX_FITS,
        description="independent residuals, each fitted on its own train_trials training trials; evaluation trial "
        "i uses fit i % fits (so the study's interval holds the fit-to-fit spread)",
    )


class ReportSpec(_Strict):
    x: str | None = None
    facet: str = "task"
    compare: list[str] | None = Field(None, min_length=2, max_length=2)
    title: str | None = Field(None, min_length=1, max_length=MAX_LABEL_CHARS)


class SpecLimits(_Strict):
    """Safety bounds on a spec's sizes; each can be raised deliberately, up to its hard ceiling."""

    trials: int = Field(1000, ge=1, le=MAX_TRIALS_PER_CELL, description="trials per cell")
    total_trials: int = Field(100_000, ge=1, le=MAX_TOTAL_TRIALS, description="trials in the campaign, both stages")
    budget: int = Field(1000, ge=1, le=MAX_BUDGET, description="rollouts per trial")
    timeout_s: float = Field(86_400.0, gt=0, le=MAX_TIMEOUT_S, description="per-trial timeout, seconds")
    retries: int = Field(10, ge=0, le=MAX_RETRIES, description="extra attempts per trial")


class CampaignSpec(_Strict):
    """A validated campaign. ``source`` is the file it came from (for messages); ``text`` its raw TOML."""

    campaign: CampaignMeta
    base: dict[str, Any] = Field(default_factory=dict)
    axes: dict[str, list[Any]] = Field(default_factory=dict)
    variants: dict[str, dict[str, Any]] = Field(min_length=1)
    residual: ResidualStage | None = None
    report: ReportSpec = Field(default_factory=ReportSpec)
    limits: SpecLimits = Field(default_factory=SpecLimits)
    source: str = Field("<string>", exclude=True)
    text: str = Field("", exclude=True)

    @property
    def name(self) -> str:
        return self.campaign.name

    def seed_axes(self) -> list[str]:
        return list(self.axes) if self.campaign.seed_by is None else list(self.campaign.seed_by)

    def variant_label(self, variant: str) -> str:
        return str(self.variants[variant].get("label", variant))

    def uses_residual(self, variant: str) -> bool:
        return bool(self.variants[variant].get("use_residual", False))

    def n_cells(self) -> int:
        """How many cells the grid has (the product of the axes' lengths), without building them."""
        return math.prod(len(values) for values in self.axes.values())

    def config_dict(self, variant: str, cell: dict[str, Any]) -> dict[str, Any]:
        """The LearnConfig fields of ``variant`` at grid ``cell`` (before residual paths are filled in)."""
        merged = dict(self.base)
        for key, value in self.variants[variant].items():
            if key in RESERVED_VARIANT_KEYS:
                continue
            if key.endswith("_params") and isinstance(value, dict) and isinstance(merged.get(key), dict):
                merged[key] = {**merged[key], **value}
            else:
                merged[key] = value
        merged.update(cell)
        return merged

    def with_trials(self, trials: int) -> CampaignSpec:
        """A copy with ``trials`` per cell (and as many residual training trials), for quick checks.

        ``trials`` is checked like ``campaign.trials``: an int (not a bool) within ``[limits] trials``, and the grid
        it makes within ``[limits] total_trials``; ConfigError (key ``trials``) otherwise.
        """
        if isinstance(trials, bool) or not isinstance(trials, int) or not 1 <= trials <= self.limits.trials:
            raise ConfigError(
                f"{self.source}: trials per cell: expected an int in [1, {self.limits.trials}] ({_raise('trials')}), "
                f"got {_short(trials)}",
                source=self.source,
                key="trials",
            )
        meta = self.campaign.model_copy(update={"trials": trials})
        residual = None if self.residual is None else self.residual.model_copy(update={"train_trials": trials})
        copy = self.model_copy(update={"campaign": meta, "residual": residual})
        problems = _size_problems(copy)
        if problems:
            raise ConfigError(f"{self.source}: {problems[0][1]}", source=self.source, key="trials")
        return copy

    def _unset(self) -> dict[str, Any]:
        """What a spec leaves out of its stored form at the default: ``residual.fits`` = 1 (older specs keep their
        stored form and digest).
        """
        return {"residual": {"fits"}} if self.residual is not None and self.residual.fits == 1 else {}

    def to_json(self) -> dict[str, Any]:
        """The spec as stored; ``limits`` only where the spec sets one (older specs keep their stored form)."""
        exclude: dict[str, Any] = self._unset()
        if self.limits == SpecLimits():
            exclude["limits"] = True
        return self.model_dump(mode="json", exclude=exclude or None)

    def digest(self) -> str:
        """A stable short hash of what the spec asks for (``[limits]`` left out: it changes no result)."""
        blob = json.dumps(self.model_dump(mode="json", exclude={**self._unset(), "limits": True}), sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _short(value: Any, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters (a message names a value; it does not reprint a huge one)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 5]}...{text[-2:]}"


def _raise(limit: str, needed: object = "N") -> str:
    return f"to allow it, raise the limit deliberately: [limits] {limit} = {needed}"


def _fail(source: str, problems: list[tuple[str, str]]) -> ConfigError:
    lines = [f"{source}: {key}: {what}" for key, what in problems]
    head = lines[0] if len(lines) == 1 else f"{source}: {len(lines)} problems\n  " + "\n  ".join(lines)
    return ConfigError(head, source=source, key=problems[0][0])


_TABLES: dict[tuple[str, ...], type[BaseModel]] = {
    (): CampaignSpec,
    ("campaign",): CampaignMeta,
    ("residual",): ResidualStage,
    ("report",): ReportSpec,
    ("limits",): SpecLimits,
}


def _pydantic_problems(exc: ValidationError, prefix: tuple[str, ...] = ()) -> list[tuple[str, str]]:
    out = []
    for err in exc.errors():
        loc = tuple(str(p) for p in (*prefix, *err["loc"]))
        key = ".".join(loc) or "<top level>"
        if err["type"] == "extra_forbidden":
            model = _TABLES.get(loc[:-1])
            allowed = [f for f in model.model_fields if f not in ("source", "text")] if model else []
            what = "unknown key" + (f"; expected one of {', '.join(allowed)}" if allowed else "")
        elif err["type"] == "missing":
            what = "missing; it is required"
        else:
            what = f"{err['msg']} (got {_short(err.get('input'))})"
        out.append((key, what))
    return out


def _check_fields(where: str, table: dict[str, Any], allowed: tuple[str, ...]) -> list[tuple[str, str]]:
    return [
        (f"{where}.{key}", f"unknown key; expected a LearnConfig field ({', '.join(allowed)})")
        for key in table
        if key not in allowed
    ]


def _raw_problems(raw: dict[str, Any]) -> list[tuple[str, str]]:
    """Values no field takes, anywhere in the file: dates and times, and tables or arrays nested too deeply."""
    problems: list[tuple[str, str]] = []
    stack: list[tuple[str, Any, int]] = [(key, value, 1) for key, value in raw.items()]
    while stack and len(problems) < 20:
        where, value, depth = stack.pop()
        if isinstance(value, datetime.date | datetime.time):  # datetime is a date
            problems.append((where, f"a date or time is not accepted anywhere in a spec (got {value.isoformat()})"))
        elif depth > MAX_DEPTH and isinstance(value, dict | list):
            problems.append((where, f"nested more than {MAX_DEPTH} tables or arrays deep"))
        elif isinstance(value, dict):
            stack += [(f"{where}.{k}", v, depth + 1) for k, v in value.items()]
        elif isinstance(value, list):
            stack += [(f"{where}[{i}]", v, depth + 1) for i, v in enumerate(value)]
    return sorted(problems)


def _name_problem(where: str, name: str, what: str) -> tuple[str, str] | None:
    if _NAME.fullmatch(name) and len(name) <= MAX_SLUG_CHARS:
        return None
    return where, f"expected {what} of at most {MAX_SLUG_CHARS} letters, digits, '_', '.', '-'; got {_short(name)}"


def _size_problems(spec: CampaignSpec) -> list[tuple[str, str]]:
    """Sizes past ``[limits]``: trials per cell, timeout, retries and the grid's trial count (counted, not built)."""
    lim, meta = spec.limits, spec.campaign
    problems = []
    if meta.trials > lim.trials:
        problems.append(
            (
                "campaign.trials",
                f"{meta.trials} trials per cell is over the limit of {lim.trials}; {_raise('trials', meta.trials)}",
            )
        )
    if meta.timeout_s > lim.timeout_s:
        problems.append(
            (
                "campaign.timeout_s",
                f"{meta.timeout_s} s is over the limit of {lim.timeout_s} s; {_raise('timeout_s', meta.timeout_s)}",
            )
        )
    if meta.retries > lim.retries:
        problems.append(
            (
                "campaign.retries",
                f"{meta.retries} retries is over the limit of {lim.retries}; {_raise('retries', meta.retries)}",
            )
        )
    cells, variants = spec.n_cells(), len(spec.variants)
    train = spec.residual.train_trials * spec.residual.fits if spec.residual is not None else 0
    total = meta.trials * cells * variants + train
    if total > lim.total_trials:
        what = (
            f"the campaign has {total:,} trials ({meta.trials} per cell x {cells:,} cells x {variants} variants"
            + (f" + {train} training trials" if train else "")
            + f"), over the limit of {lim.total_trials:,}; {_raise('total_trials', total)}"
        )
        problems.append(("campaign.trials", what))
    return problems


def _semantic_problems(spec: CampaignSpec) -> list[tuple[str, str]]:
    problems: list[tuple[str, str]] = []
    bad_name = _name_problem("campaign.name", spec.campaign.name, "a slug")
    problems += [bad_name] if bad_name else []
    problems += _check_fields("base", spec.base, _FIELDS)
    problems += _check_fields("axes", spec.axes, _FIELDS)
    for key in spec.base:
        if key in spec.axes:
            problems.append((f"base.{key}", "is also a grid axis, which always overrides it; set it in one place"))
    for key, values in spec.axes.items():
        if not values:
            problems.append((f"axes.{key}", "expected a non-empty list of values"))
        elif len({json.dumps(v, sort_keys=True) for v in values}) != len(values):
            problems.append((f"axes.{key}", f"expected distinct values; got {_short(values)}"))
    for name, overrides in spec.variants.items():
        bad_name = _name_problem(f"variants.{name}", name, "a variant name")
        problems += [bad_name] if bad_name else []
        problems += _check_fields(f"variants.{name}", overrides, _FIELDS + RESERVED_VARIANT_KEYS)
        for key in overrides:
            if key in spec.axes:
                problems.append((f"variants.{name}.{key}", "is also a grid axis; set it in [axes] or here, not both"))
        label = overrides.get("label", name)
        if not isinstance(label, str) or not 1 <= len(label) <= MAX_LABEL_CHARS:
            what = f"expected a string of 1 to {MAX_LABEL_CHARS} characters; got {_short(label)}"
            problems.append((f"variants.{name}.label", what))
        if "use_residual" in overrides and not isinstance(overrides["use_residual"], bool):
            problems.append(
                (f"variants.{name}.use_residual", f"expected true or false; got {_short(overrides['use_residual'])}")
            )
        if overrides.get("use_residual") is True and spec.residual is None:
            problems.append((f"variants.{name}.use_residual", "needs a [residual] table (what to train, on what)"))
        if overrides.get("use_residual") is True and ("residual" in overrides or "residual_path" in overrides):
            problems.append((f"variants.{name}.use_residual", "the trained residual is filled in; drop residual*"))
    seed_by = spec.campaign.seed_by or []
    for key in seed_by:
        if key not in spec.axes:
            problems.append(
                ("campaign.seed_by", f"expected axis names ({', '.join(spec.axes) or 'none'}); got {_short(key)}")
            )
    if len(set(seed_by)) != len(seed_by):
        problems.append(("campaign.seed_by", f"expected distinct axis names; got {_short(seed_by)}"))
    if spec.residual is not None and spec.residual.train_variant not in spec.variants:
        problems.append(
            (
                "residual.train_variant",
                f"expected one of {', '.join(spec.variants)}; got {_short(spec.residual.train_variant)}",
            )
        )
    rep = spec.report
    if rep.x is not None and rep.x not in spec.axes:
        problems.append(("report.x", f"expected an axis ({', '.join(spec.axes) or 'none'}); got {_short(rep.x)}"))
    if rep.facet not in spec.axes and rep.facet not in ("task", "variant"):
        problems.append(("report.facet", f"expected an axis or 'variant'; got {_short(rep.facet)}"))
    for v in rep.compare or []:
        if v not in spec.variants:
            problems.append(("report.compare", f"expected variant names ({', '.join(spec.variants)}); got {_short(v)}"))
    if rep.compare is not None and len(set(rep.compare)) != len(rep.compare):
        problems.append(("report.compare", f"expected two different variants; got {_short(rep.compare)}"))
    problems += _size_problems(spec)
    if problems:
        return list(dict.fromkeys(problems))
    return _config_problems(spec)


def _probe_cells(spec: CampaignSpec) -> Iterator[dict[str, Any]]:
    """The first cell, then each other axis value in it: every value of every axis is met once.

    ``LearnConfig`` validates each field on its own, so a value valid in these cells is valid in every cell:
    ``1 + sum(len(axis) - 1)`` configurations per variant instead of the grid's product.
    """
    first = {key: values[0] for key, values in spec.axes.items()}
    yield first
    for key, values in spec.axes.items():
        for value in values[1:]:
            yield {**first, key: value}


def _config_problems(spec: CampaignSpec) -> list[tuple[str, str]]:
    """Every configuration the grid will build is a valid LearnConfig within ``[limits] budget``."""
    problems: list[tuple[str, str]] = []
    for name in spec.variants:
        for cell in _probe_cells(spec):
            fields = spec.config_dict(name, cell)
            if spec.uses_residual(name):
                fields.update(residual=spec.residual.plugin if spec.residual else None, residual_path="<trained>")
            try:
                config = LearnConfig(**fields)
            except ValidationError as exc:
                for key, what in _pydantic_problems(exc):
                    top = key.split(".")[0]
                    where = _origin(spec, name, cell, top)
                    if where.startswith("base.") and top not in spec.base:
                        what = "missing; set it in [base], [axes] or the variant"
                    problems.append((where, what))
                continue
            if config.budget > spec.limits.budget:
                over = f"{config.budget} rollouts per trial is over the limit of {spec.limits.budget}"
                what = f"{over}; {_raise('budget', config.budget)}"
                problems.append((_origin(spec, name, cell, "budget"), what))
    # one message per distinct problem
    return list(dict.fromkeys(problems))


def parse_spec(text: str, *, source: str = "<string>") -> CampaignSpec:
    """Validate TOML text as a campaign spec (its plugins are checked by ``check_plugins``)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}", source=source, key=None) from exc
    except RecursionError as exc:
        raise ConfigError(f"{source}: not a campaign spec: arrays or tables nested too deeply", source=source) from exc
    for key in ("source", "text"):
        if key in raw:
            raise _fail(source, [(key, f"unknown key; expected one of {', '.join(_top_level())}")])
    problems = _raw_problems(raw)
    if problems:
        raise _fail(source, problems)
    try:
        spec = CampaignSpec(**raw, source=source, text=text)
    except ValidationError as exc:
        raise _fail(source, _pydantic_problems(exc)) from exc
    problems = _semantic_problems(spec)
    if problems:
        raise _fail(source, problems)
    return spec


def _top_level() -> list[str]:
    return [f for f in CampaignSpec.model_fields if f not in ("source", "text")]


def load_spec(path: str | Path, *, registry: Registry | None = None) -> CampaignSpec:
    """Read and validate a spec file; with a ``registry``, also check every plugin it uses (``check_plugins``).

    A file that cannot be read, is larger than ``MAX_SPEC_BYTES`` or is not UTF-8 text is a ConfigError naming it.
    """
    p = Path(path)
    try:
        with p.open("rb") as f:
            data = f.read(MAX_SPEC_BYTES + 1)
    except OSError as exc:
        why = exc.strerror or str(exc)
        raise ConfigError(f"{p}: cannot read the campaign spec: {why}", source=str(p)) from exc
    if len(data) > MAX_SPEC_BYTES:
        raise ConfigError(f"{p}: not a campaign spec: larger than {MAX_SPEC_BYTES // 2**20} MiB", source=str(p))
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{p}: not a campaign spec: not UTF-8 text (byte {data[exc.start]:#04x} at offset {exc.start})",
            source=str(p),
        ) from exc
    spec = parse_spec(text, source=str(p))
    if registry is not None:
        check_plugins(spec, registry)
    return spec


@dataclass(frozen=True)
class _Use:
    """One plugin the campaign's trials (or its training stage) will create, and where the spec sets it.

    name_at: where its name is set ("variants.view.explorer"); params: its parameters, None for a plugin that is
    loaded, not constructed (a trained residual: ``cls.load(path)``); params_at: parameter -> where it is set (the
    tables merge one level deep, so one table can hold values from [base] and the variant); table_at: the table's
    place when the parameter is not in it.
    """

    family: str
    name: str
    name_at: str
    params: dict[str, Any] | None
    params_at: dict[str, str]
    table_at: str


@dataclass(frozen=True)
class _Problem:
    key: str  # the spec key, as precise as known ("variants.view.explorer_params.n_regions")
    text: str  # "where: what", the line after the file name


def _origin(spec: CampaignSpec, variant: str, cell: dict[str, Any], key: str) -> str:
    """Where the value of LearnConfig field ``key`` of ``variant`` at ``cell`` is set."""
    if key in cell:
        return f"axes.{key}"
    return f"variants.{variant}.{key}" if key in spec.variants[variant] else f"base.{key}"


def _param_origins(spec: CampaignSpec, variant: str, cell: dict[str, Any], table: str) -> dict[str, str]:
    """Parameter -> where it is set, for the ``*_params`` table ``table`` (merged from [base] and the variant)."""
    values = spec.config_dict(variant, cell).get(table) or {}
    own = spec.variants[variant].get(table)
    if table in cell or not isinstance(own, dict):
        return dict.fromkeys(values, _origin(spec, variant, cell, table))
    return {k: f"variants.{variant}.{table}" if k in own else f"base.{table}" for k in values}


def _plugin_uses(spec: CampaignSpec) -> tuple[list[_Use], list[_Problem]]:
    """Every plugin the campaign's trials will create (once per distinct name, parameters and place), and the
    problems with the residual model files the variants name.
    """
    uses: dict[str, _Use] = {}
    problems: list[_Problem] = []

    def add(use: _Use) -> None:
        uses.setdefault(json.dumps(dataclasses.astuple(use), sort_keys=True, default=str), use)

    # only the axes that set a plugin field change what is created: walk their product, lazily
    names = [key for key in spec.axes if key in _PLUGIN_FIELDS]
    for variant in spec.variants:
        for combo in itertools.product(*(spec.axes[key] for key in names)):
            cell = dict(zip(names, combo, strict=True))
            c = spec.config_dict(variant, cell)
            at = {key: _origin(spec, variant, cell, key) for key in _FIELDS}
            families = [("robots", "robot"), ("compressors", "compressor"), ("explorers", "explorer")]
            if c.get("prior") == "video":
                families += [("hand_detectors", "hand_detector"), ("object_detectors", "object_detector")]
                problem = _extraction_problem(c.get("extraction_params") or {}, at["extraction_params"])
                if problem is not None:
                    problems.append(problem)
            video = c.get("video")
            if c.get("prior", "scripted") != "scripted" and video and not (Path(video) / "scene.json").is_file():
                what = f"no recording folder with a scene.json at {video!r} (a relative path is read from {Path.cwd()})"
                problems.append(_Problem(at["video"], f"{at['video']}: {what}"))
            for family, field in families:
                table = f"{field}_params"
                name = str(c.get(field, LearnConfig.model_fields[field].default))
                params = dict(c.get(table) or {})
                add(_Use(family, name, at[field], params, _param_origins(spec, variant, cell, table), at[table]))
            if spec.uses_residual(variant):
                continue  # the training stage's residual, checked below: its model does not exist yet
            if c.get("residual"):
                add(_Use("residuals", str(c["residual"]), at["residual"], None, {}, at["residual"]))
                if not c.get("residual_path"):
                    what = "a residual needs residual_path, the file of a trained model (or use_residual = true)"
                    problems.append(_Problem(at["residual"], f"{at['residual']}: {what}"))
            path = c.get("residual_path")
            if path and not Path(path).is_file():
                where = at["residual_path"]
                what = f"no such model file {path!r} (a relative path is read from {Path.cwd()})"
                problems.append(_Problem(where, f"{where}: {what}"))
    if spec.residual is not None:
        params = dict(spec.residual.params)
        add(_Use("residuals", spec.residual.plugin, "residual.plugin", params, {}, "residual.params"))
    return list(uses.values()), problems


def _extraction_problem(params: dict[str, Any], where: str) -> _Problem | None:
    """A video prior's ``extraction_params`` checked against ``PriorExtractionConfig``; the first problem, or None."""
    from pydantic import ValidationError

    from view_core.prior_extract import PriorExtractionConfig

    try:
        PriorExtractionConfig(**params)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"])
        return _Problem(f"{where}.{field}" if field else where, f"{where}: {field or 'value'}: {err['msg']}")
    return None


def _check_use(use: _Use, registry: Registry) -> _Problem | None:
    """Load the plugin and validate its parameters (nested plugins included); the first problem, or None."""
    available = registry.names(use.family)
    if use.name not in available:
        what = f"unknown {use.family[:-1]} {use.name!r}; available: {', '.join(available) or '(none)'}"
        return _Problem(use.name_at, f"{use.name_at}: {what}")
    try:
        if use.params is None:
            registry.load(use.family, use.name)
        else:
            registry.validate(use.family, use.name, use.params, where=use.table_at)
    except ConfigError as exc:
        text = str(exc)
        top = (exc.key or "").split(".")[0]
        at = use.params_at.get(top, use.table_at)
        if at != use.table_at and text.startswith(f"{use.table_at}: "):
            text = at + text[len(use.table_at) :]  # the bad value came from another table than the variant's
        place = text.split(": ", 1)[0]
        return _Problem(f"{place}.{exc.key}" if exc.key else place, text)
    except PluginError as exc:  # it does not import, or does not implement its interface
        return _Problem(use.name_at, f"{use.name_at}: {exc}")
    return None


def check_plugins(spec: CampaignSpec, registry: Registry) -> None:
    """Check every plugin the campaign's trials will create, before the first one runs.

    For each variant at each grid cell: the robot, compressor, explorer and residual names are registered, each
    plugin imports and implements its interface, and its parameter values pass its ``Params`` model, recursively
    through the plugins it names (an explorer's sampler and optimizers; ``Registry.validate``); the ``[residual]``
    stage's plugin and params likewise; and a variant's ``residual_path`` is an existing file. Raises ConfigError
    naming the file, where the value is set (``variants.view.explorer_params``, ``axes.robot_params``,
    ``base.compressor_params``), the plugin, the field and the value; ``key`` is the first problem's.
    """
    uses, problems = _plugin_uses(spec)
    problems = [p for p in (_check_use(u, registry) for u in uses) if p is not None] + problems
    if problems:
        unique = list(dict.fromkeys(problems))
        lines = [f"{spec.source}: {p.text}" for p in unique]
        head = lines[0] if len(lines) == 1 else f"{spec.source}: {len(lines)} problems\n  " + "\n  ".join(lines)
        raise ConfigError(head, source=spec.source, key=unique[0].key)
