"""The residual study's training stage: fit a residual on the solved training trials and save it in the run folder.

The paper's dataset is pairs (xi^h, xi^*) of an extracted prior and the trajectory exploration converged to, from
previously solved tasks. Here: every training trial that succeeded, its compressed prior's waypoints after the start
(the start is the robot's own home and is never distorted) paired row for row with its solution's, except rows the
solution holds at the start (an approach point the explorer skipped and never searched). A trial whose
solution has a different number of rows than its prior (a multi-object split) is left out and counted.

A study with ``residual.fits`` = K fits K residuals, each on its own ``train_trials`` training trials (the fits take
turns over the training indices: ``grid.training_fit``) with its own seed, and evaluation trial i uses fit i % K: one
fit is one draw of the training set, and the study's interval then holds the spread between draws.

Each model is an artifact named by its content: ``residual/sha256-<hex>.model`` under the run folder, recorded in the
``artifacts`` table by that sha256 and never replaced. Evaluation configs name it by that relative path (never an
absolute one), so a run folder moved or copied to another machine resumes with the same configs. Once a campaign has
a model it is reused, as long as its file is intact: a resumed, retried (``--retry-failed``) or extended campaign
evaluates every trial with the same model. A model file that is missing or altered is fitted again; when the new
one differs from a model stored evaluation trials used, the campaign is refused (restore the file, or start anew).
Before the first evaluation trial the driver loads the model once through its plugin (``check_model_loads``).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from view_core.campaign.grid import MAIN, TRAIN, training_fit, trial_seed
from view_core.campaign.rows import ArtifactRow, TrialRow
from view_core.campaign.spec import CampaignSpec
from view_core.campaign.store import ResultStore
from view_core.interfaces import Residual
from view_core.registry import Registry

__all__ = [
    "training_pairs",
    "fit_residuals",
    "check_model_loads",
    "model_name",
    "artifact_name",
    "ResidualModel",
    "ARTIFACT_NAME",
]

ARTIFACT_NAME = "residual"
MODEL_DIR = "residual"


def training_pairs(rows: Sequence[TrialRow]) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """Training trial rows -> (priors_m (N, 3), solved_m (N, 3), counts of used / skipped trials)."""
    priors, solved = [], []
    counts = {"trials": len(rows), "solved": 0, "used": 0, "mismatched_rows": 0}
    for row in rows:
        if row.status != "done" or not row.success or not row.waypoints_json:
            continue
        counts["solved"] += 1
        wps = row.waypoint_sets
        prior, solution = wps.get("prior_waypoints_m"), wps.get("solution_waypoints_m")
        if solution is None or prior is None or len(prior) != len(solution):
            counts["mismatched_rows"] += 1
            continue
        p, q = np.asarray(prior, dtype=np.float64), np.asarray(solution, dtype=np.float64)
        # rows the explorer held at the start (a direct approach to the grasp) were never searched: no correction
        moved = ~np.all(np.abs(q[1:] - q[0]) <= 1e-9, axis=1)
        priors.append(p[1:][moved])
        solved.append(q[1:][moved])
        counts["used"] += 1
    if not priors:
        return np.zeros((0, 3)), np.zeros((0, 3)), counts
    return np.concatenate(priors), np.concatenate(solved), counts


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True, kw_only=True)
class ResidualModel:
    """The campaign's trained residual: ``name`` (its path relative to the run folder, what configs hold), ``path``
    (the file here), ``sha256``, its training metadata and a note for the user (reused, refitted), if any.
    """

    name: str
    path: Path
    sha256: str
    meta: dict[str, Any]
    note: str | None = None


def model_name(sha256: str) -> str:
    """The run-folder-relative file name of a model with this content digest."""
    return f"{MODEL_DIR}/sha256-{sha256}.model"


def _intact(run_dir: Path, known: ArtifactRow) -> Path | None:
    path = run_dir / known.path
    return path if path.is_file() and _file_sha256(path) == known.sha256 else None


def artifact_name(fit: int) -> str:
    """The ``artifacts`` name of fit ``fit``'s model: ``residual`` for the first (a one-fit study's only one),
    ``residual-<k>`` for the others.
    """
    return ARTIFACT_NAME if fit == 0 else f"{ARTIFACT_NAME}-{fit}"


def fit_residuals(
    spec: CampaignSpec, store: ResultStore, campaign_id: int, run_dir: Path, registry: Registry
) -> list[ResidualModel]:
    """The campaign's residuals, one per ``residual.fits``: each the stored model when its file is intact, else
    fitted on its own training trials (``training_fit``), saved and recorded.
    """
    from view_core.campaign.runner import CampaignError

    if spec.residual is None:
        raise CampaignError(f"{spec.source}: the campaign has no [residual] table")
    rows = store.trials(campaign_id, stage=TRAIN)
    by_fit: dict[int, list[TrialRow]] = {}
    for row in rows:
        by_fit.setdefault(training_fit(spec, row.trial_index), []).append(row)
    return [
        _fit_one(spec, store, campaign_id, run_dir, registry, fit, by_fit.get(fit, []))
        for fit in range(spec.residual.fits)
    ]


def _fit_one(
    spec: CampaignSpec,
    store: ResultStore,
    campaign_id: int,
    run_dir: Path,
    registry: Registry,
    fit: int,
    rows: list[TrialRow],
) -> ResidualModel:
    from view_core.campaign.runner import CampaignError

    assert spec.residual is not None
    name_in_store = artifact_name(fit)
    which = "" if spec.residual.fits == 1 else f" {fit}"
    of_fit = "" if spec.residual.fits == 1 else f" of residual fit {fit}"
    known = store.artifact(campaign_id, name_in_store)
    if known is not None:
        path = _intact(run_dir, known)
        if path is not None:
            reused = (
                f"residual model{which} {known.sha256[:12]} reused (fitted on {known.meta.get('used', '?')} solved "
                "training trials; trials stored since are not in it)"
            )
            return ResidualModel(name=known.path, path=path, sha256=known.sha256, meta=known.meta, note=reused)
    priors, solved, counts = training_pairs(rows)
    if priors.shape[0] == 0:
        raise CampaignError(
            f"campaign {spec.name!r}: none of the {counts['trials']} training trials{of_fit} was solved "
            f"({counts['mismatched_rows']} had a solution whose rows differ from the prior): nothing to train on"
        )
    used = sorted(r.key for r in rows if r.status == "done" and r.success)
    # the first fit keeps the seed a one-fit study always had
    seed_key = f"residual|{spec.residual.seed}" + ("" if fit == 0 else f"|fit{fit}")
    seed = trial_seed(spec.campaign.seed, seed_key)
    model: Residual = registry.create("residuals", spec.residual.plugin, seed=seed, **spec.residual.params)
    stats = model.fit(priors, solved)
    folder = run_dir / MODEL_DIR
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".fit-{os.getpid()}.tmp"
    model.save(tmp)
    sha = _file_sha256(tmp)
    name = model_name(sha)
    os.replace(tmp, run_dir / name)
    meta = {
        "plugin": spec.residual.plugin,
        "params": spec.residual.params,
        "seed": seed,
        "pairs": int(priors.shape[0]),
        **counts,
        "trained_on": hashlib.sha256(json.dumps(used).encode()).hexdigest()[:16],
        "prior_error_m": float(np.mean(np.linalg.norm(solved - priors, axis=1))),
        "stats": _jsonable(stats),
    }
    if spec.residual.fits > 1:
        meta["fit_index"] = fit
    note: str | None = None
    if known is not None and known.sha256 != sha:
        users = [t.key for t in store.trials(campaign_id, stage=MAIN) if known.sha256 in t.config_json]
        if users:
            raise CampaignError(
                f"{run_dir / known.path}: the residual model{which} (sha256 {known.sha256[:12]}) that {len(users)} "
                "stored evaluation trials used is missing or altered, and fitting again gives another model; restore "
                "the file from the original run folder, or start a new campaign (another [campaign] name or --db)"
            )
        note = (
            f"residual model{which} {known.sha256[:12]} was missing or altered and unused: fitted {sha[:12]} in its "
            "place"
        )
    elif known is not None:
        note = f"residual model{which} {sha[:12]} was missing or altered: fitted again, identical"
    store.put_artifact(campaign_id, name_in_store, name, sha, meta)
    stored = store.artifact(campaign_id, name_in_store)
    return ResidualModel(name=name, path=run_dir / name, sha256=sha, meta=stored.meta if stored else meta, note=note)


def check_model_loads(model: ResidualModel, plugin: str, registry: Registry) -> None:
    """Load the model once through its plugin (whose ``load`` must not unpickle code), before any trial uses it."""
    from view_core.campaign.runner import CampaignError

    try:
        registry.load("residuals", plugin).load(model.path)
    except Exception as exc:
        raise CampaignError(
            f"{model.path}: the residual model cannot be loaded by {plugin!r}: {type(exc).__name__}: "
            f"{(str(exc).splitlines() or [''])[0]}"
        ) from exc
