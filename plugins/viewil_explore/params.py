"""The explorers' parameters, declared once: the split explorers share ``SplitParams``; ``view`` and ``ours-bo`` add
their grasp search's. The reason behind each default is in docs/decisions.md under the field's name.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from view_core.params import Params, plugin_field, plugin_params_field

__all__ = ["SplitParams", "ViewParams", "SplitBOParams", "UnifiedBOParams", "TASK_OPTIMIZER_DEFAULTS"]

#: parameters used when ``task_optimizer_params`` is None, per optimizer plugin (others get the plugin's defaults)
TASK_OPTIMIZER_DEFAULTS: dict[str, dict[str, Any]] = {"bo": {"kappa": 1.0}}


class SplitParams(Params):
    """The grasp/task split and its task phase (decisions: ``split.*``)."""

    delta_m: float = Field(0.05, ge=0, description="how far box B extends past hand and object along j-hat, m")
    object_margin_m: float = Field(0.07, ge=0, description="half-width of the cube around the object estimate in B, m")
    task_optimizer: str = plugin_field("optimizers", "bo", "the optimizer plugin of each task row")
    task_optimizer_params: dict[str, Any] | None = plugin_params_field(
        "task_optimizer", "its parameters (None: TASK_OPTIMIZER_DEFAULTS)"
    )
    task_delta_m: float = Field(0.3, ge=0, description="half-width of each task row's box around its start, m")
    freeze_m: float = Field(0.025, gt=0, description="a task row freezes under this object error, m")
    task_objective: Literal["error", "reward"] = Field(
        "error", description="what task optimizers maximise: minus the 3-D object error, or the reward"
    )
    regrasp_after: int = Field(3, ge=0, description="task rollouts in a row without the object before regrasping")
    correct_start: bool = Field(True, description="task rows start where the held object lands on the demonstration")
    object_first: bool = Field(True, description="the grasp search tries the object's grasp estimate first")
    direct_approach: bool = Field(True, description="approach rows before the grasp are held at the start")

    def task_optimizer_settings(self) -> dict[str, Any]:
        """The task optimizer's parameters, with ``TASK_OPTIMIZER_DEFAULTS`` when none are given."""
        given = self.task_optimizer_params
        return dict(TASK_OPTIMIZER_DEFAULTS.get(self.task_optimizer, {}) if given is None else given)


class ViewParams(SplitParams):
    """VIEW's quality-diversity grasp search (decisions: ``view.*``)."""

    n_regions: int = Field(100, ge=1, description="CVT centroids in box B")
    n_samples: int = Field(5000, ge=1, description="uniform samples for the k-means CVT (>= n_regions)")
    kmeans_n_init: int = Field(1, ge=1, description="k-means restarts")
    sampler: str = plugin_field("samplers", "view", "the high-level sampler plugin")
    sampler_params: dict[str, Any] | None = plugin_params_field("sampler", "its parameters")
    alpha: float = Field(0.005, ge=0, description="p_explore = clip(alpha / sigma_max, 0, 1)")
    gamma: float = Field(10.0, ge=0, description="softmax sharpness over the visited points' variation")
    epsilon_m: float = Field(0.05, gt=0, description="half-width of the local box around an exploited point, m")
    local_optimizer: str = plugin_field("optimizers", "bo", "the low-level optimizer plugin")
    local_optimizer_params: dict[str, Any] | None = plugin_params_field("local_optimizer", "its parameters")
    local_objective: Literal["variation", "reward"] = Field(
        "variation", description="what the local optimizer maximises: |R - R_0| or R"
    )

    @model_validator(mode="after")
    def _enough_samples(self) -> ViewParams:
        if self.n_samples < self.n_regions:
            raise ValueError(f"n_samples ({self.n_samples}) must be >= n_regions ({self.n_regions})")
        return self


class SplitBOParams(SplitParams):
    """The "ours-bo" ablation: one optimizer over box B for the grasp."""

    grasp_optimizer: str = plugin_field("optimizers", "bo", "the optimizer plugin over box B")
    grasp_optimizer_params: dict[str, Any] | None = plugin_params_field("grasp_optimizer", "its parameters")


class UnifiedBOParams(Params):
    """One optimizer over every waypoint (decisions: ``unified-bo.*``)."""

    optimizer: str = plugin_field("optimizers", "bo", "the optimizer plugin")
    optimizer_params: dict[str, Any] | None = plugin_params_field(
        "optimizer", "its parameters (None: TASK_OPTIMIZER_DEFAULTS)"
    )
    delta_m: float = Field(0.3, ge=0, description="half-width of each row's box around the prior, m")
    grasp_delta_m: float = Field(0.05, ge=0, description="box B's extension past hand and object for the grasp row, m")
    object_margin_m: float = Field(0.07, ge=0, description="half-width of the cube around the object estimate in B, m")
    freeze_m: float = Field(0.025, gt=0, description="done when every task row's object error is under this, m")
    objective: Literal["error", "reward"] = Field("error", description="summed minus object error, or reward")
