"""The explorers' parameters, declared once.

The defaults are the paper's method (``view``): the split explorers share ``SplitParams``; ``ViewParams`` and
``SplitBOParams`` add their grasp search's. ``viewil``, the toolkit's own method derived from VIEW, is the same model
with the switches in ``VIEWIL_DEPARTURES`` turned: ``ViewilParams`` is built from that table, so no default is
written twice. The reason behind each default is in docs/decisions.md under the field's name; each departure's
measured effect is in reports/BENCHMARKS.md ("Departures").
"""

from __future__ import annotations

import copy
from typing import Any, Literal, TypeVar

import numpy as np
from pydantic import Field, create_model, model_validator

from view_core.params import Params, plugin_field, plugin_params_field

__all__ = [
    "SplitParams",
    "ViewParams",
    "ViewilParams",
    "SplitBOParams",
    "UnifiedBOParams",
    "TASK_OPTIMIZER_DEFAULTS",
    "VIEWIL_DEPARTURES",
    "departed",
]

#: the paper gives no alpha; with its sigma (normalised by the largest variation) p_explore is alpha once any
#: candidate has changed the reward (docs/decisions.md#view.alpha)
ALPHA = 0.1

#: a probe further than this from the object probe is a search of B, not a probe around an estimate (a unit slip:
#: centimetres given as metres)
MAX_PROBE_STEP_M = 0.1

#: parameters used when ``task_optimizer_params`` is None, per optimizer plugin (others get the plugin's defaults)
TASK_OPTIMIZER_DEFAULTS: dict[str, dict[str, Any]] = {"bo": {"kappa": 1.0, "length_scale_min": 0.1}}


#: the done test's rest rule, shared by every explorer that stops on it (docs/decisions.md#split.rest_m)
REST_M_DESCRIPTION = (
    "where the demonstrated object rests (within this of its first height), the done test also wants the rollout's "
    "object within this of the demonstration's height, m (0: no)"
)


class SplitParams(Params):
    """The grasp/task split and its task phase (decisions: ``split.*``)."""

    delta_m: float = Field(0.05, ge=0, description="how far box B extends past hand and object along j-hat, m")
    object_margin_m: float = Field(
        0.0, ge=0, description="half-width of a cube around the object estimate united into B, m (0: the paper's B)"
    )
    task_optimizer: str = plugin_field("optimizers", "bo", "the optimizer plugin of each task row")
    task_optimizer_params: dict[str, Any] | None = plugin_params_field(
        "task_optimizer", "its parameters (None: TASK_OPTIMIZER_DEFAULTS)"
    )
    task_delta_m: float = Field(0.05, ge=0, description="half-width of each task row's box around its start, m")
    task_object_margin_m: float = Field(
        0.05, ge=0, description="each task row's box also covers the demonstration's object there +- this, m"
    )
    freeze_m: float = Field(
        0.025, gt=0, description="a task row freezes under this object error (a pixel reward's: at the object), m"
    )
    rest_m: float = Field(0.015, ge=0, description=REST_M_DESCRIPTION)
    task_objective: Literal["error", "reward"] = Field(
        "reward", description="what task optimizers maximise: the reward, or minus the observed 3-D object error"
    )
    done_on: Literal["objective", "error"] = Field(
        "objective", description="what the done test measures: the task objective's distance, or the 3-D error"
    )
    regrasp_after: int = Field(
        0, ge=0, description="task rollouts in a row without the object before regrasping (0: never)"
    )
    regrasp_on_tip_m: float = Field(
        0.0,
        ge=0,
        le=0.5,
        description="a task rollout whose object ends this much below its start counts toward regrasp_after, m (0: no)",
    )
    correct_start: bool = Field(False, description="task rows start where the held object lands on the demonstration")
    object_first: bool = Field(False, description="the grasp search tries the object's grasp estimate first")
    replay_grasp: Literal["prior", "object"] = Field(
        "prior", description="rollout 1's grasp row: the prior's, or with object_first the object's grasp estimate"
    )
    direct_approach: bool = Field(False, description="approach rows before the grasp are held at the start")
    end_at_release: bool = Field(
        False, description="plans end at the first release after the grasp: the rows after it are dropped"
    )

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
    alpha: float = Field(ALPHA, ge=0, description="p_explore = clip(alpha / sigma_max, 0, 1)")
    variation_scale: Literal["max", "r0"] = Field(
        "max", description="sigma_i = |R_i - R_0| over its maximum (the paper's sigma) or over |R_0|"
    )
    gamma: float = Field(10.0, ge=0, description="softmax sharpness over the visited points' variation")
    epsilon_m: float = Field(0.05, gt=0, description="half-width of the local box around an exploited point, m")
    local_optimizer: str = plugin_field("optimizers", "bo", "the low-level optimizer plugin")
    local_optimizer_params: dict[str, Any] | None = plugin_params_field("local_optimizer", "its parameters")
    local_objective: Literal["variation", "reward"] = Field(
        "reward", description="what the local optimizer maximises: R or |R - R_0|"
    )
    probe_steps_m: tuple[float, ...] = Field(
        (), description="with object_first, probes this far either side of the object probe along probe_axis, m"
    )
    probe_side_steps_m: tuple[float, ...] = Field(
        (), description="and each of those again this far either side across probe_axis, horizontally, m"
    )
    probe_axis: tuple[float, float, float] = Field(
        (0.0, 1.0, 0.0), description="the gripper's closing direction, base frame (the Panda's top-down grasp: y)"
    )

    @model_validator(mode="after")
    def _enough_samples(self) -> ViewParams:
        if self.n_samples < self.n_regions:
            raise ValueError(f"n_samples ({self.n_samples}) must be >= n_regions ({self.n_regions})")
        return self

    @model_validator(mode="after")
    def _probes(self) -> ViewParams:
        for name in ("probe_steps_m", "probe_side_steps_m"):
            steps = getattr(self, name)
            if any(not 0 < step <= MAX_PROBE_STEP_M for step in steps):
                raise ValueError(f"{name}: every step must be in (0, {MAX_PROBE_STEP_M}] m, got {steps}")
        if float(np.hypot(*self.probe_axis[:2])) < 1e-3 * float(np.linalg.norm(self.probe_axis)):
            raise ValueError(
                f"probe_axis: must be horizontal enough to have an across direction, got {self.probe_axis}"
            )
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
    object_margin_m: float = Field(
        0.0, ge=0, description="half-width of a cube around the object estimate united into B, m (0: the paper's B)"
    )
    freeze_m: float = Field(
        0.025, gt=0, description="done when held at g+1 and the last row's object error is under this, m"
    )
    rest_m: float = Field(0.015, ge=0, description=REST_M_DESCRIPTION)
    objective: Literal["error", "reward"] = Field("reward", description="summed reward, or minus object error")


#: viewil's method = the paper's with these values (field -> value); each is one switch of the departures study
#: (campaigns/departures.toml). ``alpha`` goes with ``variation_scale``: it is a fraction of |R_0| there.
VIEWIL_DEPARTURES: dict[str, Any] = {
    "object_first": True,
    "replay_grasp": "object",
    "probe_steps_m": (0.015, 0.03, 0.045),
    "probe_side_steps_m": (0.025, 0.05),
    "correct_start": True,
    "direct_approach": True,
    "end_at_release": True,
    "local_objective": "variation",
    "task_objective": "error",
    "regrasp_after": 3,
    "regrasp_on_tip_m": 0.015,
    "object_margin_m": 0.07,
    "variation_scale": "r0",
    "alpha": 0.005,
}


P = TypeVar("P", bound=Params)


def departed(model: type[P], values: dict[str, Any], name: str, *, owner: str = "viewil") -> type[P]:
    """A subclass of ``model`` named ``name`` whose defaults are ``values`` (each field's type, bounds and
    description kept), so a method derived from another states only what it changes; ``owner`` names it in the
    docstring.
    """
    fields: dict[str, Any] = {}
    for key, value in values.items():
        if key not in model.model_fields:
            raise KeyError(f"departed: {model.__name__} has no field {key!r}")
        info = copy.copy(model.model_fields[key])
        info.default = value
        fields[key] = (info.annotation, info)
    made: type[P] = create_model(name, __base__=model, __module__=__name__, **fields)
    made.__doc__ = f"{model.__name__} with {owner}'s defaults: " + ", ".join(f"{k}={v!r}" for k, v in values.items())
    return made


#: the ``viewil`` explorer's parameters: ``ViewParams`` with ``VIEWIL_DEPARTURES`` as defaults
ViewilParams = departed(ViewParams, VIEWIL_DEPARTURES, "ViewilParams")
