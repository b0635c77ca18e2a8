"""Typed records at the campaign's boundaries: what the driver writes (``TrialRecord``) and what the results database
gives back (one frozen dataclass per table, fields in the table's column order, values as SQLite stores them).

Booleans are stored as SQLite integers (0 / 1) and read back as such, and JSON columns stay text (``*_json``) with
a parsed view beside them (``cell``, ``meta``, ``expected``, ...), so an export writes exactly what the file holds.
"""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass, fields
from typing import Any, Literal, TypeVar

from view_core.learn import TrialResult
from view_core.model import Phase

__all__ = [
    "TrialStatus",
    "TrialRecord",
    "ExistingTrial",
    "CampaignRow",
    "RunRow",
    "RunStatus",
    "LeaseRow",
    "TrialRow",
    "RolloutRow",
    "GraspAgreementRow",
    "ArtifactRow",
    "column_names",
    "from_sql",
]

TrialStatus = Literal["done", "failed"]
RunStatus = Literal["running", "finished", "interrupted", "failed"]
R = TypeVar("R")


def from_sql(cls: type[R], row: sqlite3.Row) -> R:
    """A row dataclass from a ``sqlite3.Row`` whose column names are the dataclass's fields."""
    return cls(**dict(row))


def column_names(cls: type) -> list[str]:
    """The dataclass's fields, i.e. the table's (or the query's) columns in order."""
    return [f.name for f in fields(cls)]


@dataclass(frozen=True, kw_only=True)
class TrialRecord:
    """What the driver writes for one finished trial.

    result: the trial's result when it ran (status "done"), else None; error: why it failed (every attempt's first
    line, then the last attempt in full); attempts: how many times it was tried; node / worker_pid / wall_s: where
    and how long the attempt that produced it ran.
    """

    status: TrialStatus
    result: TrialResult | None
    error: str | None
    attempts: int
    node: str | None = None
    worker_pid: int | None = None
    wall_s: float | None = None


@dataclass(frozen=True)
class ExistingTrial:
    """What the database holds for a trial key, for resuming."""

    status: TrialStatus
    config_hash: str
    seed: int


@dataclass(frozen=True, kw_only=True)
class CampaignRow:
    """A row of ``campaigns``: the spec as run (TOML and JSON), its digest and seed, trials planned per stage."""

    id: int
    name: str
    source: str
    spec_toml: str
    spec_json: str
    spec_digest: str
    seed: int
    trials_per_cell: int
    expected_json: str
    created_at: float
    updated_at: float

    @property
    def expected(self) -> dict[str, int]:
        """Stage -> trials planned."""
        return {str(k): int(v) for k, v in json.loads(self.expected_json).items()}


@dataclass(frozen=True, kw_only=True)
class RunRow:
    """A row of ``runs``: one ``campaign run`` invocation.

    status: running (or killed before anyone noticed), finished, interrupted (SIGINT / SIGTERM, or found dead when
    the next driver took over its lease) or failed; reason: why it stopped; trials_done / trials_failed: kept as
    trials are written; spec_digest: the stored spec it ran; extension_json: what it added to the stored spec
    (trials per cell, axis values, variants), None for a plain run.
    """

    id: int
    campaign_id: int
    backend: str
    workers: int | None
    address: str | None
    started_at: float
    finished_at: float | None
    trials_done: int
    trials_failed: int
    wall_s: float | None
    meta_json: str
    status: RunStatus
    reason: str | None
    spec_digest: str
    extension_json: str | None

    @property
    def meta(self) -> dict[str, Any]:
        """Versions, machine, command line, backend settings (``view_core.campaign.meta.run_metadata``)."""
        return dict(json.loads(self.meta_json))

    @property
    def extension(self) -> dict[str, Any] | None:
        """What this run added to the campaign's spec (``view_core.campaign.driver``), None for a plain run."""
        return None if self.extension_json is None else dict(json.loads(self.extension_json))


@dataclass(frozen=True, kw_only=True)
class LeaseRow:
    """The ``lease`` row: the driver allowed to write (its pid and host, when it took the lease, its last
    heartbeat; ``run_id`` once its run row exists).
    """

    id: int
    token: str
    campaign: str
    run_id: int | None
    pid: int
    host: str
    acquired_at: float
    heartbeat_at: float


@dataclass(frozen=True, kw_only=True)
class TrialRow:
    """A row of ``trials``. The result columns are None for a failed trial; success, explorer_done and
    physics_success are 0 / 1; waypoints_json holds the prior, solution and true waypoints (metres).
    """

    id: int
    campaign_id: int
    run_id: int | None
    key: str
    stage: str
    variant: str
    label: str
    task: str
    noise_model: str
    noise_std_m: float
    compressor: str
    explorer: str
    residual: str | None
    cell_json: str
    trial_index: int
    seed: int
    config_hash: str
    config_json: str
    status: TrialStatus
    success: int | None
    rollouts: int | None
    grasp_rollouts: int | None
    task_rollouts: int | None
    waypoints: int | None
    explorer_done: int | None
    physics_success: int | None
    physics_reason: str | None
    object_lost_rollouts: int | None
    wall_s: float | None
    attempts: int
    node: str | None
    worker_pid: int | None
    error: str | None
    waypoints_json: str | None
    finished_at: float

    @property
    def cell(self) -> dict[str, Any]:
        """The grid cell's axis values."""
        return dict(json.loads(self.cell_json))

    @property
    def config(self) -> dict[str, Any]:
        """The trial's LearnConfig fields as stored."""
        return dict(json.loads(self.config_json))

    @property
    def waypoint_sets(self) -> dict[str, list[list[float]] | None]:
        """prior_waypoints_m / solution_waypoints_m / true_waypoints_m; {} for a failed trial."""
        return {} if not self.waypoints_json else dict(json.loads(self.waypoints_json))


@dataclass(frozen=True, kw_only=True)
class RolloutRow:
    """A row of ``rollouts`` joined with its trial's identity (``ResultStore.rollouts``). holding_grasp,
    physics_success and object_lost are 0 / 1; rewards_json: per waypoint; positions_json: (n, 3) metres.
    holding_physics: the physics judge's holding beside the camera observer's ``holding_grasp`` (0 / 1; None without
    a vision signal, and in rollouts stored before schema 3); occluded_rows: the explored plan's waypoints where the
    camera did not see the object (None in rollouts stored before schema 3).
    """

    campaign: str
    key: str
    stage: str
    variant: str
    task: str
    noise_std_m: float
    cell_json: str
    seed: int
    idx: int
    subtask: int
    phase: Phase
    score: float
    rewards_json: str
    positions_json: str
    holding_grasp: int
    physics_success: int
    object_lost: int
    sim_steps: int
    wall_s: float
    holding_physics: int | None = None
    occluded_rows: int | None = None

    @property
    def cell(self) -> dict[str, Any]:
        return dict(json.loads(self.cell_json))


@dataclass(frozen=True, kw_only=True)
class GraspAgreementRow:
    """The camera observer's grasp signal against the physics judge, over one variant's rollouts
    (``ResultStore.grasp_agreement``); task is None unless the counts are per task.

    rollouts: all of them; with_vision: those with a vision signal and the physics verdict beside it (the camera
    observer's); agree: the two say the same; vision_only: vision says held, physics not; physics_only: physics says
    held, vision not; occluded_rows: waypoints where the camera did not see the object, summed; occluded_rollouts:
    rollouts with at least one.
    """

    campaign: str
    stage: str
    variant: str
    task: str | None
    rollouts: int
    with_vision: int
    agree: int
    vision_only: int
    physics_only: int
    occluded_rows: int
    occluded_rollouts: int

    @property
    def disagree(self) -> int:
        return self.vision_only + self.physics_only

    @property
    def agreement(self) -> float | None:
        """The share of the rollouts with a vision signal where it agrees with physics; None without one."""
        return self.agree / self.with_vision if self.with_vision else None


@dataclass(frozen=True, kw_only=True)
class ArtifactRow:
    """A row of ``artifacts``: a file a stage produced (a trained residual), its sha256 (the row's identity: an
    artifact is never replaced) and metadata; ``path`` is relative to the run folder (the database's folder).
    """

    campaign_id: int
    name: str
    path: str
    sha256: str
    meta_json: str
    created_at: float

    @property
    def meta(self) -> dict[str, Any]:
        return dict(json.loads(self.meta_json))
