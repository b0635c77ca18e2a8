"""The host's safety limits, checked on every command before anything moves.

``Limits`` is the ``[limits]`` table of the host's config: a workspace box, forbidden zones (boxes the tool centre
point must never enter, e.g. the table top minus a margin), the TCP's speed and acceleration limits and defaults, the
most waypoints and the longest (estimated) duration of one plan. ``check_plan`` applies them, in that order, to a plan
that has already passed the wire's schema (finite numbers are checked again here, so the check stands on its own):

- every waypoint lies inside the workspace (to 1e-9 m);
- no straight move of the path start -> waypoint 0 -> waypoint 1 ... enters a forbidden zone (a backend's own short
  approach moves, such as a vertical pre-grasp descent, run inside the workspace's z range and are not re-checked);
- the requested speed and acceleration (or the defaults) are at most the maxima;
- the path's length at that speed takes at most ``max_plan_duration_s`` (a lower bound of the real duration; the host
  also stops a motion that runs past that time on the clock).

A violation raises ``LimitError`` naming the field (``plan.positions_m[2]``, ``speed_mps``) and the limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field, model_validator

from view_core.model import Box
from view_core.params import Params
from viewil_robot.errors import LimitError

__all__ = ["Limits", "Zone", "PlanCheck", "check_plan", "segment_enters_box", "MAX_PLAN_WAYPOINTS"]

#: the most waypoints any host may allow in one plan (the wire's bound)
MAX_PLAN_WAYPOINTS = 4096
Vec3 = tuple[float, float, float]
#: a waypoint this close outside the workspace still counts as inside (float round trips)
TOL_M = 1e-9


class Zone(Params):
    """A box the TCP must never enter. lower_m, upper_m: (3,) metres, base frame."""

    name: str = Field(min_length=1, max_length=64)
    lower_m: Vec3
    upper_m: Vec3

    @model_validator(mode="after")
    def _ordered(self) -> Zone:
        if any(h < lo for lo, h in zip(self.lower_m, self.upper_m, strict=True)):
            raise ValueError(f"upper_m {self.upper_m} is below lower_m {self.lower_m} in zone {self.name!r}")
        return self


class Limits(Params):
    """The ``[limits]`` table: finite numbers only (``Params`` refuses inf and NaN), units in the names."""

    workspace_lower_m: Vec3 = Field(description="the workspace box's lower corner, metres, base frame")
    workspace_upper_m: Vec3 = Field(description="its upper corner")
    forbidden_zones: tuple[Zone, ...] = Field((), max_length=64, description="boxes the TCP must never enter")
    max_tcp_speed_mps: float = Field(gt=0, le=5.0, description="the fastest a plan may ask the TCP to move")
    max_tcp_accel_mps2: float = Field(gt=0, le=50.0, description="the largest TCP acceleration a plan may ask for")
    default_speed_mps: float = Field(gt=0, description="the TCP speed of a plan that asks for none")
    default_accel_mps2: float = Field(gt=0, description="the TCP acceleration of a plan that asks for none")
    max_plan_waypoints: int = Field(64, ge=1, le=MAX_PLAN_WAYPOINTS, description="the most waypoints in one plan")
    max_plan_duration_s: float = Field(60.0, gt=0, le=3600.0, description="the longest one plan may take")

    @model_validator(mode="after")
    def _consistent(self) -> Limits:
        if any(h < lo for lo, h in zip(self.workspace_lower_m, self.workspace_upper_m, strict=True)):
            raise ValueError(
                f"workspace_upper_m {self.workspace_upper_m} is below workspace_lower_m {self.workspace_lower_m}"
            )
        if self.default_speed_mps > self.max_tcp_speed_mps:
            raise ValueError(
                f"default_speed_mps ({self.default_speed_mps}) is above max_tcp_speed_mps ({self.max_tcp_speed_mps})"
            )
        if self.default_accel_mps2 > self.max_tcp_accel_mps2:
            raise ValueError(
                f"default_accel_mps2 ({self.default_accel_mps2}) is above max_tcp_accel_mps2 "
                f"({self.max_tcp_accel_mps2})"
            )
        return self

    @property
    def workspace(self) -> Box:
        return Box(lower=np.array(self.workspace_lower_m), upper=np.array(self.workspace_upper_m))


@dataclass(frozen=True, kw_only=True)
class PlanCheck:
    """What a plan that passed the limits will run with: speed_mps, accel_mps2, its path length (metres, from the
    start) and the path's duration at that speed, seconds.
    """

    speed_mps: float
    accel_mps2: float
    path_m: float
    estimated_s: float


def segment_enters_box(a: np.ndarray, b: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    """Whether the straight segment a -> b ((3,) each) touches the closed box [lower, upper] (slab test)."""
    t0, t1 = 0.0, 1.0
    d = b - a
    for k in range(3):
        if abs(d[k]) < 1e-15:
            if a[k] < lower[k] or a[k] > upper[k]:
                return False
            continue
        ta, tb = (lower[k] - a[k]) / d[k], (upper[k] - a[k]) / d[k]
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 > t1:
            return False
    return True


def check_plan(
    limits: Limits,
    positions_m: np.ndarray,
    gripper: np.ndarray,
    *,
    start_m: np.ndarray,
    speed_mps: float | None = None,
    accel_mps2: float | None = None,
) -> PlanCheck:
    """Apply ``limits`` to a plan: positions_m (M, 3) metres, gripper (M,) in [0, 1], the path starting at
    ``start_m`` (3,) (the arm's home). Raises LimitError naming the first field that breaks a limit.
    """
    p = np.asarray(positions_m, dtype=np.float64)
    g = np.asarray(gripper, dtype=np.float64)
    start = np.asarray(start_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0 or g.shape != (p.shape[0],):
        raise LimitError(f"expected (M, 3) positions and (M,) gripper, got {p.shape} and {g.shape}", field="plan")
    m = p.shape[0]
    if m > limits.max_plan_waypoints:
        raise LimitError(
            f"{m} waypoints is more than max_plan_waypoints = {limits.max_plan_waypoints}", field="plan.positions_m"
        )
    for name, arr in (("plan.positions_m", p), ("plan.gripper", g)):
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            raise LimitError(f"non-finite value {arr[tuple(bad[0])]!r}", field=f"{name}[{int(bad[0][0])}]")
    if np.any((g < 0) | (g > 1)):
        raise LimitError(
            "gripper commands must lie in [0, 1]", field=f"plan.gripper[{int(np.argmax((g < 0) | (g > 1)))}]"
        )
    lo, hi = np.array(limits.workspace_lower_m), np.array(limits.workspace_upper_m)
    outside = np.any((p < lo - TOL_M) | (p > hi + TOL_M), axis=1)
    if outside.any():
        i = int(np.argmax(outside))
        raise LimitError(
            f"waypoint {p[i].tolist()} lies outside the workspace [{lo.tolist()}, {hi.tolist()}]",
            field=f"plan.positions_m[{i}]",
        )
    path = np.vstack([start[None, :], p])
    for zone in limits.forbidden_zones:
        zlo, zhi = np.array(zone.lower_m), np.array(zone.upper_m)
        for i in range(m):
            if segment_enters_box(path[i], path[i + 1], zlo, zhi):
                raise LimitError(
                    f"the move to waypoint {i} ({path[i].tolist()} -> {path[i + 1].tolist()}) enters forbidden zone "
                    f"{zone.name!r} [{list(zone.lower_m)}, {list(zone.upper_m)}]",
                    field=f"plan.positions_m[{i}]",
                )
    speed = limits.default_speed_mps if speed_mps is None else float(speed_mps)
    accel = limits.default_accel_mps2 if accel_mps2 is None else float(accel_mps2)
    for name, value, top in (
        ("speed_mps", speed, limits.max_tcp_speed_mps),
        ("accel_mps2", accel, limits.max_tcp_accel_mps2),
    ):
        if not np.isfinite(value) or value <= 0:
            raise LimitError(f"must be a positive finite number, got {value!r}", field=name)
        if value > top:
            raise LimitError(f"{value} is above the host's limit {top}", field=name)
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    estimated = length / speed
    if estimated > limits.max_plan_duration_s:
        raise LimitError(
            f"the path ({length:.3f} m at {speed} m/s) takes at least {estimated:.1f} s, more than "
            f"max_plan_duration_s = {limits.max_plan_duration_s}",
            field="plan.positions_m",
        )
    return PlanCheck(speed_mps=speed, accel_mps2=accel, path_m=length, estimated_s=estimated)
