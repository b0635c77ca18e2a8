"""Expand a campaign spec into trials: variant x axis values x trial index, each with its own derived seed.

A trial's key names it uniquely within its campaign (``main/view/noise_std_m=0.15,task=pick/0007``); its seed is
derived from the campaign seed and the key's seed part (stage, ``seed_by`` axis values, index — not the variant), so
results do not depend on how many workers ran the campaign or in which order, and every variant sees the same scenes
and distorted priors.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import ValidationError

from view_core.campaign.spec import CampaignSpec
from view_core.config import LearnConfig
from view_core.errors import ConfigError

__all__ = [
    "PlannedTrial",
    "cells",
    "iter_cells",
    "cell_at",
    "trial_seed",
    "format_value",
    "expand",
    "iter_trials",
    "expand_training",
    "iter_training",
    "training_fit",
    "count_trials",
]

MAIN = "main"
TRAIN = "train"
#: configs kept while streaming, one per (variant, cell, residual fit): the same object for every trial index there
_CONFIG_CACHE = 4096


@dataclass(frozen=True, kw_only=True)
class PlannedTrial:
    """One trial to run: ``config`` and ``seed`` are everything it depends on; ``key`` is its identity."""

    key: str
    stage: str
    variant: str
    cell: tuple[tuple[str, Any], ...]
    index: int
    seed: int
    config: LearnConfig

    @property
    def cell_dict(self) -> dict[str, Any]:
        return dict(self.cell)


def format_value(value: Any) -> str:
    """A stable text form of an axis value, used in keys and seeds (floats by repr: 0.1 stays 0.1)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (int, str)):
        return str(value)
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def iter_cells(spec: CampaignSpec) -> Iterator[dict[str, Any]]:
    """Every combination of axis values, in the spec's order (one empty cell when there are no axes), lazily."""
    names = list(spec.axes)
    for combo in itertools.product(*(spec.axes[n] for n in names)):
        yield dict(zip(names, combo, strict=True))


def cells(spec: CampaignSpec) -> list[dict[str, Any]]:
    """``iter_cells`` as a list."""
    return list(iter_cells(spec))


def cell_at(spec: CampaignSpec, number: int) -> dict[str, Any]:
    """Cell ``number`` of ``iter_cells`` (0-based; the last axis varies fastest), without building the others."""
    n = spec.n_cells()
    if not 0 <= number < n:
        raise IndexError(f"cell {number} of a grid of {n}")
    cell: dict[str, Any] = {}
    for name in reversed(list(spec.axes)):
        values = spec.axes[name]
        number, i = divmod(number, len(values))
        cell[name] = values[i]
    return {name: cell[name] for name in spec.axes}


def trial_seed(campaign_seed: int, seed_key: str) -> int:
    """A 31-bit seed from the campaign seed and a trial's seed key.

    ``SeedSequence(entropy=campaign_seed, spawn_key=<first 16 bytes of sha256(seed_key) as 4 uint32>)``, first
    word of its state, masked to 31 bits: stable across platforms, processes and Python's hash randomisation.
    """
    words = np.frombuffer(hashlib.sha256(seed_key.encode()).digest()[:16], dtype="<u4")
    seq = np.random.SeedSequence(entropy=campaign_seed, spawn_key=tuple(int(w) for w in words))
    return int(seq.generate_state(1, dtype=np.uint32)[0]) & 0x7FFFFFFF


def _cell_text(cell: dict[str, Any]) -> str:
    """Axis values by axis name (sorted: reordering [axes] in the file changes neither keys nor seeds)."""
    return ",".join(f"{k}={format_value(cell[k])}" for k in sorted(cell)) or "-"


def _planned(
    spec: CampaignSpec,
    stage: str,
    variant: str,
    cell: dict[str, Any],
    index: int,
    fields: dict[str, Any],
    config: LearnConfig | None = None,
) -> PlannedTrial:
    """The trial; ``config``, when given, is ``LearnConfig(**fields)`` already built for another index."""
    seed_cell = {k: cell[k] for k in spec.seed_axes() if k in cell}
    seed = trial_seed(spec.campaign.seed, f"{stage}|{_cell_text(seed_cell)}|{index}")
    if config is None:
        try:
            config = LearnConfig(**fields)
        except ValidationError as exc:  # parse_spec already built these; this guards specs assembled in code
            raise ConfigError(
                f"{spec.source}: variants.{variant}: {exc}", source=spec.source, key=f"variants.{variant}"
            ) from exc
    return PlannedTrial(
        key=f"{stage}/{variant}/{_cell_text(cell)}/{index:04d}",
        stage=stage,
        variant=variant,
        cell=tuple(cell.items()),
        index=index,
        seed=seed,
        config=config,
    )


def _check_size(spec: CampaignSpec) -> None:
    """Refuse a grid past ``[limits] total_trials`` by its count, before building any of it (specs made in code)."""
    counts = count_trials(spec)
    total = sum(counts.values())
    if total > spec.limits.total_trials:
        raise ConfigError(
            f"{spec.source}: campaign.trials: the campaign has {total:,} trials, over the limit of "
            f"{spec.limits.total_trials:,}; raise it deliberately with [limits] total_trials = N",
            source=spec.source,
            key="campaign.trials",
        )


def _residual_fields(spec: CampaignSpec, residual_path: str | Sequence[str] | None) -> list[dict[str, Any]] | None:
    """What a ``use_residual`` variant's config gets, one per fit; ConfigError when it needs models and none, or not
    one per fit, were given.
    """
    users = [v for v in spec.variants if spec.uses_residual(v)]
    if not users:
        return None
    paths = [residual_path] if isinstance(residual_path, str) else list(residual_path or ())
    if not paths or spec.residual is None:
        raise ConfigError(
            f"{spec.source}: variants.{users[0]}: uses the trained residual but none was given "
            "(run the training stage first)",
            source=spec.source,
            key=f"variants.{users[0]}.use_residual",
        )
    if len(paths) not in (1, spec.residual.fits):
        raise ConfigError(
            f"{spec.source}: residual.fits: {spec.residual.fits} fits, but {len(paths)} models were given",
            source=spec.source,
            key="residual.fits",
        )
    return [{"residual": spec.residual.plugin, "residual_path": path} for path in paths]


def iter_trials(spec: CampaignSpec, *, residual_path: str | Sequence[str] | None = None) -> Iterator[PlannedTrial]:
    """The evaluation trials, one at a time, in ``expand``'s order: memory does not grow with the grid.

    Checked when called, before any trial is built: the count is within ``[limits] total_trials``, and variants
    with ``use_residual`` have ``residual_path``: the model the training stage saved, or one per fit (trial index
    i of such a variant gets fit i % ``residual.fits``).
    """
    _check_size(spec)
    return _stream(spec, _residual_fields(spec, residual_path))


def _stream(spec: CampaignSpec, residual: list[dict[str, Any]] | None) -> Iterator[PlannedTrial]:
    # one config per (variant, cell, fit), up to _CONFIG_CACHE of them
    configs: dict[tuple[str, int, int], LearnConfig] = {}
    for index in range(spec.campaign.trials):
        for number, cell in enumerate(iter_cells(spec)):
            for variant in spec.variants:
                fields = spec.config_dict(variant, cell)
                fit = 0
                if spec.uses_residual(variant) and residual is not None:
                    fit = index % len(residual)
                    fields.update(residual[fit])
                trial = _planned(spec, MAIN, variant, cell, index, fields, configs.get((variant, number, fit)))
                if len(configs) < _CONFIG_CACHE:
                    configs.setdefault((variant, number, fit), trial.config)
                yield trial


def expand(spec: CampaignSpec, *, residual_path: str | Sequence[str] | None = None) -> list[PlannedTrial]:
    """The evaluation trials, index-major (every cell gets its first trials before any gets its last).

    Variants with ``use_residual`` need ``residual_path``: the model the training stage saved, or one per fit. A
    list of ``iter_trials``; a grid past ``[limits] total_trials`` is refused by its count before any trial is built.
    """
    return list(iter_trials(spec, residual_path=residual_path))


def training_fit(spec: CampaignSpec, index: int) -> int:
    """The residual fit a training trial (by its index) belongs to: the fits take turns, so growing
    ``train_trials`` keeps every stored trial in its fit.
    """
    return index % (spec.residual.fits if spec.residual is not None else 1)


def iter_training(spec: CampaignSpec) -> Iterator[PlannedTrial]:
    """The residual study's training trials, one at a time: ``train_trials`` per fit, each fit cycling over the
    cells (trial index i belongs to fit ``training_fit(spec, i)``).
    """
    _check_size(spec)
    return _stream_training(spec)


def _stream_training(spec: CampaignSpec) -> Iterator[PlannedTrial]:
    if spec.residual is None:
        return
    n, fits = spec.n_cells(), spec.residual.fits
    variant = spec.residual.train_variant
    for index in range(spec.residual.train_trials * fits):
        cell = cell_at(spec, (index // fits) % n)
        yield _planned(spec, TRAIN, variant, cell, index, spec.config_dict(variant, cell))


def expand_training(spec: CampaignSpec) -> list[PlannedTrial]:
    """The residual study's training trials: ``train_trials`` per fit, each fit cycling over the grid's cells."""
    return list(iter_training(spec))


def count_trials(spec: CampaignSpec) -> dict[str, int]:
    """How many trials each stage has, counted from the spec's sizes: nothing is built, whatever the grid's size."""
    main = spec.campaign.trials * spec.n_cells() * len(spec.variants)
    return {TRAIN: spec.residual.train_trials * spec.residual.fits if spec.residual else 0, MAIN: main}
