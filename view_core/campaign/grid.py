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
from dataclasses import dataclass
from typing import Any

import numpy as np

from view_core.campaign.spec import CampaignSpec
from view_core.config import LearnConfig
from view_core.errors import ConfigError

__all__ = ["PlannedTrial", "cells", "trial_seed", "format_value", "expand", "expand_training", "count_trials"]

MAIN = "main"
TRAIN = "train"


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


def cells(spec: CampaignSpec) -> list[dict[str, Any]]:
    """Every combination of axis values, in the spec's order (one empty cell when there are no axes)."""
    names = list(spec.axes)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(spec.axes[n] for n in names))]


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
    spec: CampaignSpec, stage: str, variant: str, cell: dict[str, Any], index: int, fields: dict[str, Any]
) -> PlannedTrial:
    seed_cell = {k: cell[k] for k in spec.seed_axes() if k in cell}
    seed = trial_seed(spec.campaign.seed, f"{stage}|{_cell_text(seed_cell)}|{index}")
    try:
        config = LearnConfig(**fields)
    except Exception as exc:  # parse_spec already built these; this guards specs assembled in code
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


def expand(spec: CampaignSpec, *, residual_path: str | None = None) -> list[PlannedTrial]:
    """The evaluation trials, index-major (every cell gets its first trials before any gets its last).

    Variants with ``use_residual`` need ``residual_path``: the model the training stage saved.
    """
    out = []
    grid = cells(spec)
    for index in range(spec.campaign.trials):
        for cell in grid:
            for variant in spec.variants:
                fields = spec.config_dict(variant, cell)
                if spec.uses_residual(variant):
                    if residual_path is None or spec.residual is None:
                        raise ConfigError(
                            f"{spec.source}: variants.{variant}: uses the trained residual but none was given "
                            "(run the training stage first)",
                            source=spec.source,
                            key=f"variants.{variant}.use_residual",
                        )
                    fields.update(residual=spec.residual.plugin, residual_path=residual_path)
                out.append(_planned(spec, MAIN, variant, cell, index, fields))
    return out


def expand_training(spec: CampaignSpec) -> list[PlannedTrial]:
    """The residual study's training trials: ``train_trials`` in total, cycling over the grid's cells."""
    if spec.residual is None:
        return []
    grid = cells(spec)
    variant = spec.residual.train_variant
    out = []
    for index in range(spec.residual.train_trials):
        cell = grid[index % len(grid)]
        out.append(_planned(spec, TRAIN, variant, cell, index, spec.config_dict(variant, cell)))
    return out


def count_trials(spec: CampaignSpec) -> dict[str, int]:
    """How many trials each stage has, without building configs."""
    main = spec.campaign.trials * len(cells(spec)) * len(spec.variants)
    return {TRAIN: spec.residual.train_trials if spec.residual else 0, MAIN: main}
