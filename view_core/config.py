"""Typed configuration of one learning trial, validated before anything runs.

``LearnConfig`` is strict: ``true`` is not a number, ``"5"`` is not an int, ``1e9`` is not an int and inf/NaN are
refused, so a value that would silently mean something else fails where it is written. Numbers have hard upper bounds
(``MAX_BUDGET``, ``MAX_NOISE_STD_M``) far beyond any sensible experiment; a campaign spec's ``[limits]`` table sets
tighter, raisable bounds below them (``view_core.campaign.spec``).
"""

from __future__ import annotations

import hashlib
import json
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from view_core.model import RewardUnit

__all__ = [
    "LearnConfig",
    "LATER_FIELDS",
    "VIDEO_PRIOR_FIELDS",
    "MAX_BUDGET",
    "MAX_CLUTTER",
    "MAX_NOISE_STD_M",
    "MAX_NAME_CHARS",
    "MAX_PATH_CHARS",
]

#: the most rollouts one trial may take (a campaign's ``[limits] budget`` defaults far lower)
MAX_BUDGET = 1_000_000
#: the largest prior or camera noise sigma, metres: ten times any robot's reach
MAX_NOISE_STD_M = 10.0
#: the longest plugin name
MAX_NAME_CHARS = 200
#: the longest model or recording path
MAX_PATH_CHARS = 4096
#: the most distractors a trial's own recording may have
MAX_CLUTTER = 12


#: the LearnConfig fields a video prior's demonstration depends on (besides task, robot and seed)
VIDEO_PRIOR_FIELDS = (
    "prior",
    "video",
    "clutter",
    "hand_detector",
    "hand_detector_params",
    "object_detector",
    "object_detector_params",
    "extraction_params",
)
#: LearnConfig fields added after campaigns were first stored: left out of ``digest`` at their defaults
LATER_FIELDS = (*VIDEO_PRIOR_FIELDS, "observer", "observer_params")


class LearnConfig(BaseModel):
    """Everything a trial depends on besides its seed: a trial is a pure function of (config, seed).

    Plugin names are looked up in the registry; ``*_params`` are passed to the plugin's constructor, whose ``Params``
    model validates them (``view_core.params``). Every field is validated on its own (no check spans two fields),
    so a campaign can validate each grid axis value as the field it sets.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)

    task: Literal["pick", "push", "move"]
    robot: str = Field("pybullet-panda", min_length=1, max_length=MAX_NAME_CHARS)
    robot_params: dict[str, Any] = Field(default_factory=dict)
    compressor: str = Field("squishe", min_length=1, max_length=MAX_NAME_CHARS)
    compressor_params: dict[str, Any] = Field(default_factory=dict)
    explorer: str = Field("viewil", min_length=1, max_length=MAX_NAME_CHARS)
    explorer_params: dict[str, Any] = Field(default_factory=dict)
    noise_model: Literal["none", "gaussian", "tanh"] = "gaussian"
    noise_std_m: float = Field(
        0.15,
        ge=0.0,
        le=MAX_NOISE_STD_M,
        description="Gaussian per-axis sigma of the prior's waypoints, metres",
    )
    object_noise_std_m: float = Field(
        0.01,
        ge=0.0,
        le=MAX_NOISE_STD_M,
        description="per-axis sigma of the camera's 3-D bias (calibration, deprojection), metres: one offset on the "
        "demonstration's object track and on every rollout's observed object positions, so rewards cancel it and "
        "acting on the object estimate (a grasp) does not",
    )
    residual: str | None = Field(
        None, min_length=1, max_length=MAX_NAME_CHARS, description="residual plugin name; needs residual_path"
    )
    residual_path: str | None = Field(None, max_length=MAX_PATH_CHARS)
    budget: int = Field(100, ge=1, le=MAX_BUDGET, description="rollouts in total, the first prior replay included")
    reward_unit: RewardUnit = "px"
    prior: Literal["scripted", "video", "video-truth"] = Field(
        "scripted",
        description="scripted: the robot's own demonstration (the paper's simulations); video: extracted from a "
        "recording of a person by the detectors below; video-truth: that recording's ground truth, a perfect "
        "extraction (view_core.video_prior)",
    )
    video: str | None = Field(
        None,
        min_length=1,
        max_length=MAX_PATH_CHARS,
        description="the recording folder of a video prior; without one each trial records its own (task, clutter, "
        "seed) through its robot",
    )
    clutter: int = Field(0, ge=0, le=MAX_CLUTTER, description="distractor objects in a trial's own recording")
    hand_detector: str = Field("marker", min_length=1, max_length=MAX_NAME_CHARS)
    hand_detector_params: dict[str, Any] = Field(default_factory=dict)
    object_detector: str = Field("color", min_length=1, max_length=MAX_NAME_CHARS)
    object_detector_params: dict[str, Any] = Field(default_factory=dict)
    observer: Literal["state", "camera"] = Field(
        "state",
        description="what the explorer learns a rollout did to the object from: state, the robot's object state "
        "plus the camera bias (simulation); camera, the robot's own RGB-D views at the waypoints through "
        "object_detector (pixels, depth, a vision grasp signal: view_core.camera_observer)",
    )
    observer_params: dict[str, Any] = Field(
        default_factory=dict, description="CameraObserverConfig fields (view_core.camera_observer)"
    )
    extraction_params: dict[str, Any] = Field(
        default_factory=dict, description="PriorExtractionConfig fields (view_core.prior_extract) for a video prior"
    )

    @model_validator(mode="before")
    @classmethod
    def _plain_values(cls, data: Any) -> Any:
        """Numpy scalars (``np.int64(30)``, ``np.bool_``) as the Python values they stand for; nothing else changes."""
        if not isinstance(data, dict):
            return data
        return {
            k: v.item() if isinstance(v, np.generic) and not isinstance(v, np.str_ | np.bytes_) else v
            for k, v in data.items()
        }

    def digest(self) -> str:
        """A stable short hash of the configuration (for the results database). Fields added after results were
        first stored (``LATER_FIELDS``) count only when they differ from their defaults, so every configuration
        written before them keeps its digest and its stored trials.
        """
        data = self.model_dump(mode="json")
        for key in LATER_FIELDS:
            if getattr(self, key) == type(self).model_fields[key].get_default(call_default_factory=True):
                del data[key]
        blob = json.dumps(data, sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]
