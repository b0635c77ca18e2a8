"""The agent-agnostic reward (paper eq. 1): minus the distance between the object's position in the demonstration
and in the rollout, at each waypoint.

Distances are in pixels when both tracks have pixels (fewer transformation errors, as the paper argues), else metres.
They are bounded: an object flung out of the workspace or out of view scores the bound, never an outlier that
swamps the statistics the explorers compute from reward variation (docs/decisions.md#reward.bounded).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from view_core.errors import ShapeError
from view_core.model import Feedback, ObjectTrack, Plan, RewardUnit, RolloutResult

__all__ = ["RewardModel"]


@dataclass(frozen=True, kw_only=True)
class RewardModel:
    """unit: "px" or "m"; max_px, max_m: the bound on a distance, pixels and metres (``run_trial`` passes half the
    camera's image diagonal as max_px). A lost object scores the bound on every row.
    """

    unit: RewardUnit = "px"
    max_px: float = 400.0
    max_m: float = 0.5

    def __post_init__(self) -> None:
        if self.unit not in ("px", "m"):
            raise ShapeError(f"RewardModel.unit: expected 'px' or 'm', got {self.unit!r}")
        if self.max_px <= 0 or self.max_m <= 0:
            raise ShapeError("RewardModel: max_px and max_m must be positive")

    def feedback(self, demo: ObjectTrack, plan: Plan, rollout: RolloutResult) -> Feedback:
        """Rewards for ``plan`` (rows aligned by ``plan.index`` into ``demo``) from ``rollout``."""
        if len(rollout) != len(plan):
            raise ShapeError(f"rollout has {len(rollout)} waypoints but the plan has {len(plan)}")
        n_demo = demo.positions_m.shape[0]
        if plan.index.min() < 0 or plan.index.max() >= n_demo:
            raise ShapeError(f"Plan.index out of range for a demonstration of {n_demo} waypoints")
        want_m = demo.positions_m[plan.index]
        err_m = np.linalg.norm(rollout.object_positions_m - want_m, axis=1)
        err_m = np.where(np.isfinite(err_m), np.minimum(err_m, self.max_m), self.max_m)
        if rollout.object_lost:
            err_m = np.full_like(err_m, self.max_m)
        if self.unit == "px":
            if demo.pixels is None or rollout.object_pixels is None:
                raise ShapeError("RewardModel(unit='px') needs pixel tracks in both the demonstration and the rollout")
            d = np.linalg.norm(rollout.object_pixels - demo.pixels[plan.index], axis=1)
            d = np.where(np.isfinite(d), np.minimum(d, self.max_px), self.max_px)
            if rollout.object_lost:
                d = np.full_like(d, self.max_px)
        else:
            d = err_m
        return Feedback(
            plan=plan,
            rewards=-d,
            object_error_m=err_m,
            holding=rollout.holding,
            object_lost=rollout.object_lost,
            rollout=rollout,
        )
