"""Campaign specs: a TOML file naming a base configuration, variants, grid axes, trials per cell and a seed scheme.

A spec is validated completely before anything runs: unknown keys, wrong types and configurations that
``LearnConfig`` rejects (``parse_spec``), then every plugin the trials will create, loaded and its parameter values
checked against its ``Params`` model, nested plugins included, and every residual model file (``check_plugins``,
which ``viewil campaign run`` calls before the first trial); problems are reported with the file, the key and what
was expected.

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
    # and variants that set ``use_residual = true`` (reserved) are evaluated with the trained model

    [report]
    x = "noise_std_m"         # an axis drawn as the x axis of line plots (default: grouped bars)
    facet = "task"            # the axis bars are grouped by / learning curves are split by
    compare = ["view", "view-residual"]   # baseline, treatment: report the percentage change in rollouts

Seed scheme: the trial seed depends on the campaign seed, the stage, the ``seed_by`` axis values and the trial index,
never on the variant, so every arm of a study sees the same scene and the same distorted prior for the same trial.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from view_core.config import LearnConfig
from view_core.errors import ConfigError, PluginError
from view_core.registry import Registry

__all__ = ["CampaignMeta", "ResidualStage", "ReportSpec", "CampaignSpec", "load_spec", "parse_spec", "check_plugins"]

#: variant keys that are not LearnConfig fields
RESERVED_VARIANT_KEYS = ("label", "use_residual")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_FIELDS = tuple(LearnConfig.model_fields)


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class CampaignMeta(_Strict):
    name: str = Field(description="a short slug: letters, digits, '_', '.', '-'")
    description: str = ""
    seed: int = Field(0, ge=0)
    trials: int = Field(50, ge=1, description="trials per cell")
    timeout_s: float = Field(1800.0, gt=0, description="per-trial wall-clock limit, seconds")
    retries: int = Field(2, ge=0, description="extra attempts before a trial is recorded failed")
    seed_by: list[str] | None = Field(None, description="axes the trial seed depends on; default all axes")


class ResidualStage(_Strict):
    plugin: str = "mlp"
    params: dict[str, Any] = Field(default_factory=dict)
    train_trials: int = Field(50, ge=1, description="training trials in total, spread over the grid's cells")
    train_variant: str
    seed: int = Field(0, ge=0, description="the residual's own training seed (mixed with the campaign seed)")


class ReportSpec(_Strict):
    x: str | None = None
    facet: str = "task"
    compare: list[str] | None = Field(None, min_length=2, max_length=2)
    title: str | None = None


class CampaignSpec(_Strict):
    """A validated campaign. ``source`` is the file it came from (for messages); ``text`` its raw TOML."""

    campaign: CampaignMeta
    base: dict[str, Any] = Field(default_factory=dict)
    axes: dict[str, list[Any]] = Field(default_factory=dict)
    variants: dict[str, dict[str, Any]] = Field(min_length=1)
    residual: ResidualStage | None = None
    report: ReportSpec = Field(default_factory=ReportSpec)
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
        """A copy with ``trials`` per cell (and as many residual training trials), for quick checks."""
        meta = self.campaign.model_copy(update={"trials": trials})
        residual = None if self.residual is None else self.residual.model_copy(update={"train_trials": trials})
        return self.model_copy(update={"campaign": meta, "residual": residual})

    def to_json(self) -> dict[str, Any]:
        return self.model_dump(mode="json")

    def digest(self) -> str:
        blob = json.dumps(self.to_json(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def _fail(source: str, problems: list[tuple[str, str]]) -> ConfigError:
    lines = [f"{source}: {key}: {what}" for key, what in problems]
    head = lines[0] if len(lines) == 1 else f"{source}: {len(lines)} problems\n  " + "\n  ".join(lines)
    return ConfigError(head, source=source, key=problems[0][0])


_TABLES: dict[tuple[str, ...], type[BaseModel]] = {
    (): CampaignSpec,
    ("campaign",): CampaignMeta,
    ("residual",): ResidualStage,
    ("report",): ReportSpec,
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
            what = f"{err['msg']} (got {err.get('input')!r})"
        out.append((key, what))
    return out


def _check_fields(where: str, table: dict[str, Any], allowed: tuple[str, ...]) -> list[tuple[str, str]]:
    return [
        (f"{where}.{key}", f"unknown key; expected a LearnConfig field ({', '.join(allowed)})")
        for key in table
        if key not in allowed
    ]


def _semantic_problems(spec: CampaignSpec) -> list[tuple[str, str]]:
    problems: list[tuple[str, str]] = []
    if not _NAME.match(spec.campaign.name):
        problems.append(("campaign.name", f"expected a slug of letters, digits, '_', '.', '-'; got {spec.name!r}"))
    problems += _check_fields("base", spec.base, _FIELDS)
    problems += _check_fields("axes", spec.axes, _FIELDS)
    for key, values in spec.axes.items():
        if not values:
            problems.append((f"axes.{key}", "expected a non-empty list of values"))
        elif len({json.dumps(v, sort_keys=True) for v in values}) != len(values):
            problems.append((f"axes.{key}", f"expected distinct values; got {values!r}"))
    for name, overrides in spec.variants.items():
        if not _NAME.match(name):
            problems.append((f"variants.{name}", "expected a variant name of letters, digits, '_', '.', '-'"))
        problems += _check_fields(f"variants.{name}", overrides, _FIELDS + RESERVED_VARIANT_KEYS)
        for key in overrides:
            if key in spec.axes:
                problems.append((f"variants.{name}.{key}", "is also a grid axis; set it in [axes] or here, not both"))
        if "use_residual" in overrides and not isinstance(overrides["use_residual"], bool):
            problems.append(
                (f"variants.{name}.use_residual", f"expected true or false; got {overrides['use_residual']!r}")
            )
        if overrides.get("use_residual") and spec.residual is None:
            problems.append((f"variants.{name}.use_residual", "needs a [residual] table (what to train, on what)"))
        if overrides.get("use_residual") and ("residual" in overrides or "residual_path" in overrides):
            problems.append((f"variants.{name}.use_residual", "the trained residual is filled in; drop residual*"))
    for key in spec.campaign.seed_by or []:
        if key not in spec.axes:
            problems.append(
                ("campaign.seed_by", f"expected axis names ({', '.join(spec.axes) or 'none'}); got {key!r}")
            )
    if spec.residual is not None and spec.residual.train_variant not in spec.variants:
        problems.append(
            (
                "residual.train_variant",
                f"expected one of {', '.join(spec.variants)}; got {spec.residual.train_variant!r}",
            )
        )
    rep = spec.report
    if rep.x is not None and rep.x not in spec.axes:
        problems.append(("report.x", f"expected an axis ({', '.join(spec.axes) or 'none'}); got {rep.x!r}"))
    if rep.facet not in spec.axes and rep.facet not in ("task", "variant"):
        problems.append(("report.facet", f"expected an axis or 'variant'; got {rep.facet!r}"))
    for v in rep.compare or []:
        if v not in spec.variants:
            problems.append(("report.compare", f"expected variant names ({', '.join(spec.variants)}); got {v!r}"))
    if problems:
        return problems
    # every configuration the grid will build must be a valid LearnConfig (the first failing cell per variant)
    from view_core.campaign.grid import cells

    probes = cells(spec)
    for name in spec.variants:
        for cell in probes:
            fields = spec.config_dict(name, cell)
            if spec.uses_residual(name):
                fields.update(residual=spec.residual.plugin if spec.residual else None, residual_path="<trained>")
            try:
                LearnConfig(**fields)
            except ValidationError as exc:
                for key, what in _pydantic_problems(exc):
                    if key in cell:
                        where = f"axes.{key}"
                    elif key in spec.variants[name]:
                        where = f"variants.{name}.{key}"
                    else:
                        where = f"base.{key}"
                        if key not in spec.base:
                            what = "missing; set it in [base], [axes] or the variant"
                    problems.append((where, what))
                break
    # one message per distinct problem
    return list(dict.fromkeys(problems))


def parse_spec(text: str, *, source: str = "<string>") -> CampaignSpec:
    """Validate TOML text as a campaign spec (its plugins are checked by ``check_plugins``)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}", source=source, key=None) from exc
    for key in ("source", "text"):
        if key in raw:
            raise _fail(source, [(key, f"unknown key; expected one of {', '.join(_top_level())}")])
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
    """Read and validate a spec file; with a ``registry``, also check every plugin it uses (``check_plugins``)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the campaign spec: {exc.strerror}", source=str(p)) from exc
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
    from view_core.campaign.grid import cells

    uses: dict[str, _Use] = {}
    problems: list[_Problem] = []

    def add(use: _Use) -> None:
        uses.setdefault(json.dumps(dataclasses.astuple(use), sort_keys=True, default=str), use)

    for variant in spec.variants:
        for cell in cells(spec):
            c = spec.config_dict(variant, cell)
            at = {key: _origin(spec, variant, cell, key) for key in _FIELDS}
            for family, field in (("robots", "robot"), ("compressors", "compressor"), ("explorers", "explorer")):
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
