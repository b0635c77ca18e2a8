"""Campaign specs: a TOML file naming a base configuration, variants, grid axes, trials per cell and a seed scheme.

A spec is validated completely before anything runs: unknown keys, wrong types, configurations that ``LearnConfig``
rejects, and plugin names that are not registered are all reported with the file, the key and what was expected.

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

import hashlib
import json
import re
import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from view_core.config import LearnConfig
from view_core.errors import PluginError, SpecError
from view_core.registry import Registry

__all__ = ["CampaignMeta", "ResidualStage", "ReportSpec", "CampaignSpec", "load_spec", "parse_spec", "check_plugins"]

#: variant keys that are not LearnConfig fields
RESERVED_VARIANT_KEYS = ("label", "use_residual")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_FIELDS = tuple(LearnConfig.model_fields)
#: explorer_params keys that name plugins of another family: "sampler" / "*_sampler", "optimizer" / "*_optimizer"
_NESTED_PLUGINS = {"sampler": "samplers", "optimizer": "optimizers"}


def _nested_family(key: str) -> str | None:
    for suffix, family in _NESTED_PLUGINS.items():
        if key == suffix or key.endswith("_" + suffix):
            return family
    return None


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


def _fail(source: str, problems: list[tuple[str, str]]) -> SpecError:
    lines = [f"{source}: {key}: {what}" for key, what in problems]
    head = lines[0] if len(lines) == 1 else f"{source}: {len(lines)} problems\n  " + "\n  ".join(lines)
    return SpecError(head, source=source, key=problems[0][0])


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
    """Validate TOML text as a campaign spec (plugin names are checked by ``check_plugins``)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{source}: not valid TOML: {exc}", source=source, key=None) from exc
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
    """Read and validate a spec file; with a ``registry``, also check every plugin name it uses."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(f"{p}: cannot read the campaign spec: {exc.strerror}", source=str(p)) from exc
    spec = parse_spec(text, source=str(p))
    if registry is not None:
        check_plugins(spec, registry)
    return spec


def _plugin_uses(spec: CampaignSpec) -> list[tuple[str, str, str, dict[str, Any]]]:
    """(where, family, name, constructor params) for every plugin the campaign's trials will create."""
    from view_core.campaign.grid import cells

    uses = []
    for variant in spec.variants:
        for cell in cells(spec):
            c = spec.config_dict(variant, cell)

            def origin(key: str, cell: dict[str, Any] = cell, variant: str = variant) -> str:
                if key in cell:
                    return f"axes.{key}"
                return f"variants.{variant}.{key}" if key in spec.variants[variant] else f"base.{key}"

            robot = c.get("robot", LearnConfig.model_fields["robot"].default)
            compressor = c.get("compressor", LearnConfig.model_fields["compressor"].default)
            explorer = c.get("explorer", LearnConfig.model_fields["explorer"].default)
            uses.append((origin("robot"), "robots", robot, dict(c.get("robot_params", {}))))
            uses.append((origin("compressor"), "compressors", compressor, dict(c.get("compressor_params", {}))))
            eparams = dict(c.get("explorer_params", {}))
            uses.append((origin("explorer"), "explorers", explorer, eparams))
            for key, value in eparams.items():
                family = _nested_family(key)
                if family is not None and isinstance(value, str):
                    uses.append((f"{origin('explorer_params')}.{key}", family, value, {}))
            if c.get("residual"):
                uses.append((origin("residual"), "residuals", c["residual"], {}))
    if spec.residual is not None:
        uses.append(("residual.plugin", "residuals", spec.residual.plugin, dict(spec.residual.params)))
    return list({(w, f, n, json.dumps(p, sort_keys=True)): (w, f, n, p) for w, f, n, p in uses}.values())


def check_plugins(spec: CampaignSpec, registry: Registry, *, load: bool = False) -> None:
    """Raise SpecError if the spec names a plugin that is not registered (listing the available ones).

    With ``load``, also import each plugin and check its constructor accepts the spec's parameters, so a typo in a
    parameter name fails here rather than in every trial.
    """
    problems: list[tuple[str, str]] = []
    for where, family, name, params in _plugin_uses(spec):
        available = registry.names(family)
        if name not in available:
            singular = family[:-1]
            problems.append((where, f"unknown {singular} {name!r}; available: {', '.join(available) or '(none)'}"))
            continue
        if load:
            problem = _check_params(registry, family, name, params)
            if problem:
                problems.append((where, problem))
    if problems:
        raise _fail(spec.source, list(dict.fromkeys(problems)))


def _check_params(registry: Registry, family: str, name: str, params: dict[str, Any]) -> str | None:
    import inspect

    try:
        cls = registry.load(family, name)
    except PluginError as exc:
        return str(exc)
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):  # a class whose signature cannot be read: leave it to the first trial
        return None
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values()):
        return None
    unknown = sorted(k for k in params if k not in sig.parameters)
    if unknown:
        accepted = [p for p in sig.parameters if p not in ("problem", "registry", "seed", "bounds", "x0")]
        return (
            f"{family[:-1]} {name!r} has no parameter {', '.join(unknown)}; it accepts {', '.join(accepted) or 'none'}"
        )
    return None
