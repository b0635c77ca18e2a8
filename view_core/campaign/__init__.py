"""Ablation campaigns: TOML specs expanded into seeded trials, run serially or on Ray, stored in SQLite.

- ``load_spec(path, registry=...)`` / ``parse_spec(text)`` -> ``CampaignSpec`` (validated); ``check_plugins(spec,
  registry)``: every plugin the trials will create loaded and its parameter values checked, before the first trial.
- ``expand(spec)`` / ``expand_training(spec)`` -> ``PlannedTrial`` (key, seed, ``LearnConfig``), or streamed with
  ``iter_trials`` / ``iter_training``; ``count_trials`` counts without building; ``trial_seed``.
- ``ResultStore(path)``: the WAL results database (campaigns, runs, trials, rollouts, artifacts, the run lease);
  one driver at a time holds its lease (``LeaseHeld`` otherwise); its rows are the dataclasses ``CampaignRow``,
  ``RunRow``, ``TrialRow``, ``RolloutRow``, ``ArtifactRow``; the driver writes ``TrialRecord``s. ``ResultReader(path)``
  opens it read-only for reports, status and export; ``grasp_agreement`` counts the camera observer's grasp signal
  against the physics judge (``GraspAgreementRow``).
- ``compare_specs(stored, spec)``: same spec, a subset, an explicit extension (``--extend``) or a refused change.
- ``TrialWorker``: runs one trial at a time, owning its robot and its ``DemoCache``; reports a ``TrialAttempt``.
- ``SerialBackend`` / ``RayBackend``: run trials with retries and per-trial timeouts (``RetryPolicy``).
- ``run_campaign(spec, backend=..., db_path=...)``: plan, skip what is stored, run, stream into the store;
  SIGINT/SIGTERM end it with ``RunInterrupted`` and the run marked interrupted.
- ``export(db, out)``: CSV / Parquet of trials or rollouts.
"""

from view_core.campaign.driver import (
    ProgressState,
    RichProgress,
    RunInterrupted,
    RunSummary,
    compare_specs,
    default_db_path,
    run_campaign,
)
from view_core.campaign.export import export
from view_core.campaign.grid import (
    PlannedTrial,
    cell_at,
    cells,
    count_trials,
    expand,
    expand_training,
    iter_cells,
    iter_training,
    iter_trials,
    trial_seed,
)
from view_core.campaign.rows import (
    ArtifactRow,
    CampaignRow,
    GraspAgreementRow,
    RolloutRow,
    RunRow,
    TrialRecord,
    TrialRow,
)
from view_core.campaign.runner import (
    Backend,
    Batch,
    CampaignError,
    RayBackend,
    RetryPolicy,
    SerialBackend,
    ray_temp_dir,
)
from view_core.campaign.spec import CampaignSpec, check_plugins, load_spec, parse_spec
from view_core.campaign.store import LeaseHeld, ResultReader, ResultStore
from view_core.campaign.worker import DEFAULT_ROBOT_FACTORY, DEFAULT_TRIAL_FN, TrialAttempt, TrialWorker

__all__ = [
    "ArtifactRow",
    "Backend",
    "CampaignError",
    "CampaignRow",
    "CampaignSpec",
    "DEFAULT_ROBOT_FACTORY",
    "DEFAULT_TRIAL_FN",
    "PlannedTrial",
    "ProgressState",
    "RayBackend",
    "LeaseHeld",
    "ResultReader",
    "ResultStore",
    "RunInterrupted",
    "compare_specs",
    "RetryPolicy",
    "Batch",
    "RichProgress",
    "GraspAgreementRow",
    "RolloutRow",
    "RunRow",
    "RunSummary",
    "SerialBackend",
    "TrialAttempt",
    "TrialRecord",
    "TrialRow",
    "TrialWorker",
    "cell_at",
    "cells",
    "iter_cells",
    "iter_trials",
    "iter_training",
    "check_plugins",
    "count_trials",
    "default_db_path",
    "expand",
    "expand_training",
    "export",
    "load_spec",
    "parse_spec",
    "ray_temp_dir",
    "run_campaign",
    "trial_seed",
]
