"""The residual study's training stage: fit a residual on the solved training trials and save it in the run folder.

The paper's dataset is pairs (xi^h, xi^*) of an extracted prior and the trajectory exploration converged to, from
previously solved tasks. Here: every training trial that succeeded, its compressed prior's waypoints after the start
(the start is the robot's own home and is never distorted) paired row for row with its solution's, except rows the
solution holds at the start (an approach point the explorer skipped and never searched). A trial whose
solution has a different number of rows than its prior (a multi-object split) is left out and counted.

The model file's name carries a digest of the training set, so a changed training set gives a new file and new
evaluation configs (a resumed campaign then refuses to mix results from two residuals) while an unchanged one reuses
the saved model.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from view_core.campaign.grid import TRAIN, trial_seed
from view_core.campaign.rows import TrialRow
from view_core.campaign.spec import CampaignSpec
from view_core.campaign.store import ResultStore
from view_core.interfaces import Residual
from view_core.registry import Registry

__all__ = ["training_pairs", "fit_residual", "ARTIFACT_NAME"]

ARTIFACT_NAME = "residual"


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


def fit_residual(
    spec: CampaignSpec, store: ResultStore, campaign_id: int, run_dir: Path, registry: Registry
) -> tuple[Path, dict[str, Any]]:
    """Fit (or reuse) the campaign's residual; returns the saved model's path and its training metadata."""
    from view_core.campaign.runner import CampaignError

    if spec.residual is None:
        raise CampaignError(f"{spec.source}: the campaign has no [residual] table")
    rows = store.trials(campaign_id, stage=TRAIN)
    priors, solved, counts = training_pairs(rows)
    if priors.shape[0] == 0:
        raise CampaignError(
            f"campaign {spec.name!r}: none of the {counts['trials']} training trials was solved "
            f"({counts['mismatched_rows']} had a solution whose rows differ from the prior): nothing to train on"
        )
    used = sorted(r.key for r in rows if r.status == "done" and r.success)
    digest = hashlib.sha256(
        json.dumps([spec.residual.model_dump(mode="json"), used, priors.tolist(), solved.tolist()]).encode()
    ).hexdigest()[:12]
    path = (run_dir / "residual" / f"{spec.residual.plugin}-{digest}.model").resolve()
    known = store.artifact(campaign_id, ARTIFACT_NAME)
    if known and known.path == str(path) and path.exists() and _file_sha256(path) == known.sha256:
        return path, known.meta
    seed = trial_seed(spec.campaign.seed, f"residual|{spec.residual.seed}")
    model: Residual = registry.create("residuals", spec.residual.plugin, seed=seed, **spec.residual.params)
    stats = model.fit(priors, solved)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    meta = {
        "plugin": spec.residual.plugin,
        "params": spec.residual.params,
        "seed": seed,
        "pairs": int(priors.shape[0]),
        **counts,
        "prior_error_m": float(np.mean(np.linalg.norm(solved - priors, axis=1))),
        "stats": _jsonable(stats),
    }
    store.put_artifact(campaign_id, ARTIFACT_NAME, str(path), _file_sha256(path), meta)
    return path, meta
