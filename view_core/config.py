"""Typed configuration of one learning trial, validated before anything runs."""

from __future__ import annotations

import hashlib
import json
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from view_core.model import RewardUnit

__all__ = ["LearnConfig"]


class LearnConfig(BaseModel):
    """Everything a trial depends on besides its seed: a trial is a pure function of (config, seed).

    Plugin names are looked up in the registry; ``*_params`` are passed to the plugin's constructor.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    task: Literal["pick", "push", "move"]
    robot: str = "pybullet-panda"
    robot_params: dict[str, Any] = Field(default_factory=dict)
    compressor: str = "squishe"
    compressor_params: dict[str, Any] = Field(default_factory=dict)
    explorer: str = "view"
    explorer_params: dict[str, Any] = Field(default_factory=dict)
    noise_model: Literal["none", "gaussian", "tanh"] = "gaussian"
    noise_std_m: float = Field(0.15, ge=0.0, description="Gaussian per-axis sigma of the prior's waypoints, metres")
    object_noise_std_m: float = Field(
        0.01,
        ge=0.0,
        description="per-axis sigma of the camera's 3-D bias (calibration, deprojection), metres: one offset on the "
        "demonstration's object track and on every rollout's observed object positions, so rewards cancel it and "
        "acting on the object estimate (a grasp) does not",
    )
    residual: str | None = Field(None, description="residual plugin name; needs residual_path")
    residual_path: str | None = None
    budget: int = Field(100, ge=1, description="rollouts in total, the first prior replay included")
    reward_unit: RewardUnit = "px"

    def digest(self) -> str:
        """A stable short hash of the configuration (for the results database)."""
        blob = json.dumps(self.model_dump(mode="json"), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]
