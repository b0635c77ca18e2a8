"""The data model: trajectories, priors, plans, rollouts and tasks.

Conventions, everywhere in viewil:
- positions are metres in the robot base frame, shape (N, 3);
- pixels are (u, v) image coordinates of the fixed camera, shape (N, 2), float;
- times are seconds from the start of the recording or rollout, shape (N,);
- ``contact`` is what the *demonstrator* did (its hand touches the object) and ``gripper`` is what the *robot* is
  commanded to do (0 = open, 1 = closed). They are separate channels and never stand in for each other.

Every container is a frozen keyword-only dataclass that validates and freezes its arrays on construction.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from view_core.arrays import as_array
from view_core.errors import ShapeError

__all__ = [
    "Box",
    "Camera",
    "Trajectory",
    "ObjectTrack",
    "Prior",
    "Demonstration",
    "Scene",
    "SceneObject",
    "TaskSpec",
    "TaskKind",
    "Plan",
    "RolloutResult",
    "Subtask",
    "Feedback",
    "Phase",
    "RewardUnit",
]

TaskKind = Literal["pick", "push", "move"]
#: what an explorer's next ask explores: the grasp (rows up to g+1) or the task (the rows after the grasp)
Phase = Literal["grasp", "task"]
#: the unit of ``Feedback.rewards``: pixels of the fixed camera, or metres
RewardUnit = Literal["px", "m"]
#: plans whose positions agree to this (metres) are the same plan, so one that travelled as JSON still matches
SAME_PLAN_ATOL_M = 1e-9


@dataclass(frozen=True, kw_only=True)
class Box:
    """An axis-aligned box. lower, upper: (d,) float64, same units as the points it bounds."""

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        lo = as_array("Box.lower", self.lower, (None,))
        hi = as_array("Box.upper", self.upper, (lo.shape[0],))
        if np.any(hi < lo):
            raise ShapeError(f"Box: upper {hi.tolist()} is below lower {lo.tolist()}")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def dim(self) -> int:
        return int(self.lower.shape[0])

    def clip(self, x: np.ndarray) -> np.ndarray:
        return np.clip(x, self.lower, self.upper)

    def contains(self, x: np.ndarray, *, tol: float = 1e-12) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        return np.all((x >= self.lower - tol) & (x <= self.upper + tol), axis=-1)

    def intersect(self, other: Box) -> Box:
        lo = np.maximum(self.lower, other.lower)
        hi = np.minimum(self.upper, other.upper)
        return Box(lower=lo, upper=np.maximum(hi, lo))


@dataclass(frozen=True, kw_only=True)
class Camera:
    """A pinhole RGB-D camera fixed in the robot base frame.

    world_from_camera: (4, 4) float64, the camera pose; camera axes are OpenCV's (x right, y down, z forward).
    """

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    world_from_camera: np.ndarray

    def __post_init__(self) -> None:
        T = as_array("Camera.world_from_camera", self.world_from_camera, (4, 4))
        object.__setattr__(self, "world_from_camera", T)
        if self.width_px <= 0 or self.height_px <= 0:
            raise ShapeError(f"Camera: image size must be positive, got {self.width_px}x{self.height_px}")

    @property
    def diagonal_px(self) -> float:
        return float(np.hypot(self.width_px, self.height_px))

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """points_m: (N, 3) metres, base frame -> (N, 2) pixels. Points behind the camera give NaN."""
        p = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
        R, t = self.world_from_camera[:3, :3], self.world_from_camera[:3, 3]
        pc = (p - t) @ R  # camera frame: R^T (p - t)
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx_px * pc[:, 0] / z + self.cx_px
            v = self.fy_px * pc[:, 1] / z + self.cy_px
        uv = np.stack([u, v], axis=1)
        uv[z <= 0] = np.nan
        return uv

    def depth(self, points_m: np.ndarray) -> np.ndarray:
        """points_m: (N, 3) -> (N,) depth along the optical axis, metres."""
        p = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
        R, t = self.world_from_camera[:3, :3], self.world_from_camera[:3, 3]
        return ((p - t) @ R)[:, 2]

    def deproject(self, pixels: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """pixels: (N, 2), depth_m: (N,) along the optical axis -> (N, 3) metres, base frame."""
        uv = np.atleast_2d(np.asarray(pixels, dtype=np.float64))
        d = np.asarray(depth_m, dtype=np.float64).reshape(-1)
        x = (uv[:, 0] - self.cx_px) / self.fx_px * d
        y = (uv[:, 1] - self.cy_px) / self.fy_px * d
        pc = np.stack([x, y, d], axis=1)
        R, t = self.world_from_camera[:3, :3], self.world_from_camera[:3, 3]
        return pc @ R.T + t


def _times(name: str, value: Any) -> np.ndarray:
    t = as_array(name, value, (None,))
    if t.shape[0] > 1 and np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise ShapeError(f"{name}: times must be strictly increasing; t[{i}]={t[i]} >= t[{i + 1}]={t[i + 1]}")
    return t


@dataclass(frozen=True, kw_only=True)
class Trajectory:
    """A timed hand path.

    times_s: (N,) seconds, strictly increasing; positions_m: (N, 3) metres, base frame;
    contact: (N,) bool, the demonstrator touches the object; gripper: (N,) float in [0, 1], the robot's command.
    """

    times_s: np.ndarray
    positions_m: np.ndarray
    contact: np.ndarray
    gripper: np.ndarray

    def __post_init__(self) -> None:
        t = _times("Trajectory.times_s", self.times_s)
        n = t.shape[0]
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "positions_m", as_array("Trajectory.positions_m", self.positions_m, (n, 3)))
        object.__setattr__(self, "contact", as_array("Trajectory.contact", self.contact, (n,), dtype=bool))
        g = as_array("Trajectory.gripper", self.gripper, (n,))
        if np.any((g < 0) | (g > 1)):
            raise ShapeError("Trajectory.gripper: commands must lie in [0, 1]")
        object.__setattr__(self, "gripper", g)

    def __len__(self) -> int:
        return int(self.times_s.shape[0])

    def take(self, indices: np.ndarray) -> Trajectory:
        i = np.asarray(indices, dtype=np.int64)
        return Trajectory(
            times_s=self.times_s[i], positions_m=self.positions_m[i], contact=self.contact[i], gripper=self.gripper[i]
        )

    def with_positions(self, positions_m: np.ndarray) -> Trajectory:
        return replace(self, positions_m=positions_m)


@dataclass(frozen=True, kw_only=True)
class ObjectTrack:
    """Where the manipulated object was, sample by sample.

    times_s: (N,); positions_m: (N, 3) metres, base frame; pixels: (N, 2) or None when there is no camera.
    """

    tag: str
    times_s: np.ndarray
    positions_m: np.ndarray
    pixels: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = _times("ObjectTrack.times_s", self.times_s)
        n = t.shape[0]
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "positions_m", as_array("ObjectTrack.positions_m", self.positions_m, (n, 3)))
        if self.pixels is not None:
            object.__setattr__(self, "pixels", as_array("ObjectTrack.pixels", self.pixels, (n, 2)))

    def take(self, indices: np.ndarray) -> ObjectTrack:
        i = np.asarray(indices, dtype=np.int64)
        px = None if self.pixels is None else self.pixels[i]
        return ObjectTrack(tag=self.tag, times_s=self.times_s[i], positions_m=self.positions_m[i], pixels=px)


@dataclass(frozen=True, kw_only=True)
class Prior:
    """What was extracted from one demonstration: the hand path and the object's track, sample-aligned."""

    hand: Trajectory
    obj: ObjectTrack

    def __post_init__(self) -> None:
        if len(self.hand) != self.obj.times_s.shape[0]:
            raise ShapeError(f"Prior: hand has {len(self.hand)} samples but obj has {self.obj.times_s.shape[0]}")
        if not np.allclose(self.hand.times_s, self.obj.times_s):
            raise ShapeError("Prior: hand and object tracks must share their sample times")

    @property
    def tag(self) -> str:
        return self.obj.tag

    def __len__(self) -> int:
        return len(self.hand)

    def take(self, indices: np.ndarray) -> Prior:
        return Prior(hand=self.hand.take(indices), obj=self.obj.take(indices))

    def with_hand_positions(self, positions_m: np.ndarray) -> Prior:
        return replace(self, hand=self.hand.with_positions(positions_m))


@dataclass(frozen=True, kw_only=True)
class SceneObject:
    """One more object on the table than the manipulated one, as a person set it up: a distractor, or another
    sub-task's target (``role`` "target": a cup like the first).

    shape and size_m: "box" (dx, dy, dz), "cylinder" (radius, height) or "sphere" (radius,), metres;
    rgba: (4,) in [0, 1]; position_m: (3,) its centre standing on the table, metres, base frame; yaw_rad about z.
    """

    name: str
    shape: Literal["box", "cylinder", "sphere"]
    size_m: tuple[float, ...]
    rgba: tuple[float, float, float, float]
    position_m: np.ndarray
    yaw_rad: float = 0.0
    role: Literal["distractor", "target"] = "distractor"

    def __post_init__(self) -> None:
        where = f"SceneObject({self.name!r})"
        sizes = {"box": 3, "cylinder": 2, "sphere": 1}
        if self.shape not in sizes:
            raise ShapeError(f"{where}.shape: expected one of box, cylinder, sphere; got {self.shape!r}")
        if self.role not in ("distractor", "target"):
            raise ShapeError(f"{where}.role: expected distractor or target; got {self.role!r}")
        size = tuple(float(v) for v in self.size_m)
        if len(size) != sizes[self.shape] or not all(np.isfinite(v) and v > 0 for v in size):
            raise ShapeError(f"{where}.size_m: a {self.shape} takes {sizes[self.shape]} positive sizes, got {size}")
        rgba = tuple(float(v) for v in self.rgba)
        if len(rgba) != 4 or not all(0.0 <= v <= 1.0 for v in rgba):
            raise ShapeError(f"{where}.rgba: expected 4 numbers in [0, 1], got {rgba}")
        if not np.isfinite(self.yaw_rad):
            raise ShapeError(f"{where}.yaw_rad: expected a finite number, got {self.yaw_rad!r}")
        object.__setattr__(self, "size_m", size)
        object.__setattr__(self, "rgba", rgba)
        object.__setattr__(self, "yaw_rad", float(self.yaw_rad))
        object.__setattr__(self, "position_m", as_array(f"{where}.position_m", self.position_m, (3,)))


@dataclass(frozen=True, kw_only=True)
class Scene:
    """Where things are before a rollout. object_position_m: (3,) the manipulated object's base position, metres;
    others: every other object on the table (default none). A simulated world builds them all; a real arm, which
    cannot place objects, ignores ``others``.
    """

    object_position_m: np.ndarray
    object_yaw_rad: float = 0.0
    others: tuple[SceneObject, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "object_position_m", as_array("Scene.object_position_m", self.object_position_m, (3,)))
        others = tuple(self.others)
        if not all(isinstance(o, SceneObject) for o in others):
            raise ShapeError("Scene.others: expected SceneObject items")
        object.__setattr__(self, "others", others)


@dataclass(frozen=True, kw_only=True)
class TaskSpec:
    """What success means, judged from the object's physical state (independent of the reward).

    goal_m: (3,) where the object should end (for pick: its lifted position; only the rise is judged).
    """

    kind: TaskKind
    goal_m: np.ndarray
    tolerance_m: float = 0.04
    lift_m: float = 0.05

    def __post_init__(self) -> None:
        if self.kind not in ("pick", "push", "move"):
            raise ShapeError(f"TaskSpec.kind: expected one of pick, push, move; got {self.kind!r}")
        object.__setattr__(self, "goal_m", as_array("TaskSpec.goal_m", self.goal_m, (3,)))


@dataclass(frozen=True, kw_only=True)
class Demonstration:
    """A recorded demonstration and its ground truth.

    keyframes: (K,) int, indices into the prior's samples of the demonstrator's own waypoints (start first);
    true_waypoints_m: (K, 3) the positions the demonstrator commanded there (the xi* a perfect extraction would give).
    """

    prior: Prior
    task: TaskSpec
    scene: Scene
    keyframes: np.ndarray
    true_waypoints_m: np.ndarray
    camera: Camera | None = None

    def __post_init__(self) -> None:
        k = as_array("Demonstration.keyframes", self.keyframes, (None,), dtype=np.int64)
        object.__setattr__(self, "keyframes", k)
        object.__setattr__(
            self, "true_waypoints_m", as_array("Demonstration.true_waypoints_m", self.true_waypoints_m, (k.shape[0], 3))
        )


@dataclass(frozen=True, kw_only=True)
class Plan:
    """Waypoints for a robot to visit in order, starting from its home pose.

    positions_m: (M, 3) metres, base frame; gripper: (M,) command in [0, 1] applied on arrival at each waypoint
    (a waypoint where the command goes from open to closed is a grasp: robots approach it from above);
    index: (M,) int, which prior waypoint each one stands for (aligns the rollout with the demonstration).
    """

    positions_m: np.ndarray
    gripper: np.ndarray
    index: np.ndarray

    def __post_init__(self) -> None:
        p = as_array("Plan.positions_m", self.positions_m, (None, 3))
        m = p.shape[0]
        if m == 0:
            raise ShapeError("Plan.positions_m: a plan needs at least one waypoint")
        object.__setattr__(self, "positions_m", p)
        g = as_array("Plan.gripper", self.gripper, (m,))
        if np.any((g < 0) | (g > 1)):
            raise ShapeError("Plan.gripper: commands must lie in [0, 1]")
        object.__setattr__(self, "gripper", g)
        object.__setattr__(self, "index", as_array("Plan.index", self.index, (m,), dtype=np.int64))

    def __len__(self) -> int:
        return int(self.positions_m.shape[0])

    def same_as(self, other: Plan) -> bool:
        """True when ``other`` is this plan: same rows and gripper commands, positions equal to 1e-9 m."""
        return (
            len(self) == len(other)
            and np.array_equal(self.index, other.index)
            and np.array_equal(self.gripper, other.gripper)
            and bool(np.allclose(self.positions_m, other.positions_m, rtol=0.0, atol=SAME_PLAN_ATOL_M))
        )

    def grasp_rows(self) -> np.ndarray:
        """Rows where the gripper closes (open -> closed, the robot starts open)."""
        prev = np.concatenate([[0.0], self.gripper[:-1]])
        return np.flatnonzero((self.gripper >= 0.5) & (prev < 0.5))

    def to_dict(self) -> dict[str, Any]:
        return {
            "positions_m": self.positions_m.tolist(),
            "gripper": self.gripper.tolist(),
            "index": self.index.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Plan:
        for key in ("positions_m", "gripper", "index"):
            if key not in data:
                raise ShapeError(f"Plan: missing field {key!r}")
        return cls(positions_m=data["positions_m"], gripper=data["gripper"], index=data["index"])


@dataclass(frozen=True, kw_only=True)
class RolloutResult:
    """What a robot observed while executing a plan, sampled on arrival at each waypoint (after its gripper action).

    ee_positions_m, object_positions_m: (M, 3) metres; object_pixels: (M, 2) or None;
    holding: (M,) bool, the gripper holds the object there; object_start_m, object_final_m: (3,) at the
    start and after the plan settled; object_upright: the object's axis is within ~20 deg of vertical at the end;
    object_lost: the object left the workspace (flung, fell off the table) and its track is not trustworthy;
    frames: (F, H, W, 3) uint8 when rendering was asked for, else None; view_rows (K,) int64, strictly increasing
    rows in [0, M), with waypoint_rgb (K, H, W, 3) uint8 and waypoint_depth_m (K, H, W) float32 (metres along the
    optical axis, NaN where there is no reading): the robot camera's view on arrival at those waypoints, when asked
    for (``execute(plan, waypoint_frames=...)``), else None (views without view_rows are of every row);
    object_m_per_px: (M,) metres, per row, of the object's least visible motion that shifts it one pixel in the camera
    that observed it (a ``CameraObserver``'s reading), else None; fingers_blocked: (M,) bool, the gripper's own sense
    on arrival at each row that its closed fingers stopped on something before closing fully (a Robotiq's object
    detection; the simulated Panda's fingers held apart), or None where the robot does not report it.
    """

    ee_positions_m: np.ndarray
    object_positions_m: np.ndarray
    holding: np.ndarray
    object_start_m: np.ndarray
    object_final_m: np.ndarray
    object_upright: bool
    object_lost: bool = False
    object_pixels: np.ndarray | None = None
    sim_steps: int = 0
    duration_s: float = 0.0
    frames: np.ndarray | None = None
    view_rows: np.ndarray | None = None
    waypoint_rgb: np.ndarray | None = None
    waypoint_depth_m: np.ndarray | None = None
    object_m_per_px: np.ndarray | None = None
    fingers_blocked: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        ee = as_array("RolloutResult.ee_positions_m", self.ee_positions_m, (None, 3))
        m = ee.shape[0]
        object.__setattr__(self, "ee_positions_m", ee)
        object.__setattr__(
            self, "object_positions_m", as_array("RolloutResult.object_positions_m", self.object_positions_m, (m, 3))
        )
        object.__setattr__(self, "holding", as_array("RolloutResult.holding", self.holding, (m,), dtype=bool))
        object.__setattr__(self, "object_start_m", as_array("RolloutResult.object_start_m", self.object_start_m, (3,)))
        object.__setattr__(self, "object_final_m", as_array("RolloutResult.object_final_m", self.object_final_m, (3,)))
        if self.object_pixels is not None:
            # pixels may be NaN when the object is out of view; that is data, not an error
            px = as_array("RolloutResult.object_pixels", self.object_pixels, (m, 2), finite=False)
            object.__setattr__(self, "object_pixels", px)
        if self.object_m_per_px is not None:
            # NaN where the camera never measured the object (a lost rollout); that is data, not an error
            scale = as_array("RolloutResult.object_m_per_px", self.object_m_per_px, (m,), finite=False)
            if np.any(scale <= 0):
                raise ShapeError("RolloutResult.object_m_per_px: metres per pixel must be > 0")
            object.__setattr__(self, "object_m_per_px", scale)
        if self.fingers_blocked is not None:
            blocked = as_array("RolloutResult.fingers_blocked", self.fingers_blocked, (m,), dtype=bool)
            object.__setattr__(self, "fingers_blocked", blocked)
        if (self.waypoint_rgb is None) != (self.waypoint_depth_m is None):
            raise ShapeError("RolloutResult: waypoint_rgb and waypoint_depth_m come together (both or neither)")
        if self.waypoint_rgb is not None and self.waypoint_depth_m is not None:
            rows = np.arange(m) if self.view_rows is None else np.asarray(self.view_rows)
            if rows.ndim != 1 or (rows.size and (rows[0] < 0 or rows[-1] >= m or np.any(np.diff(rows) <= 0))):
                raise ShapeError(f"RolloutResult.view_rows: expected increasing rows in [0, {m}), got {rows.tolist()}")
            object.__setattr__(self, "view_rows", rows.astype(np.int64))
            k = rows.shape[0]
            rgb = np.asarray(self.waypoint_rgb)
            depth = np.asarray(self.waypoint_depth_m)
            if rgb.dtype != np.uint8 or rgb.ndim != 4 or rgb.shape[0] != k or rgb.shape[3] != 3:
                raise ShapeError(
                    f"RolloutResult.waypoint_rgb: expected ({k}, H, W, 3) uint8, got {rgb.shape} {rgb.dtype}"
                )
            if depth.shape != rgb.shape[:3]:
                raise ShapeError(f"RolloutResult.waypoint_depth_m: expected {rgb.shape[:3]}, got {depth.shape}")
        elif self.view_rows is not None:
            raise ShapeError("RolloutResult.view_rows: given without waypoint views")

    def __len__(self) -> int:
        return int(self.ee_positions_m.shape[0])


@dataclass(frozen=True, kw_only=True)
class Subtask:
    """One single-object piece of a prior, split at its contact changes.

    prior: the compressed waypoints of this piece (its first is where the piece starts);
    grasp_index: row of the first contact waypoint (omega_grasp) within ``prior``;
    offset: row of this piece's first waypoint in the whole compressed prior.
    The grasp phase is rows [0, grasp_index + 1]; the task phase rows [grasp_index + 1, end].
    """

    prior: Prior
    grasp_index: int
    offset: int = 0

    def __post_init__(self) -> None:
        n = len(self.prior)
        if not 0 < self.grasp_index < n - 1:
            raise ShapeError(
                f"Subtask.grasp_index: need a waypoint before and after the grasp; got {self.grasp_index} of {n}"
            )

    @property
    def n_waypoints(self) -> int:
        return len(self.prior)

    @property
    def grasp_rows(self) -> np.ndarray:
        return np.arange(0, self.grasp_index + 2)

    @property
    def task_rows(self) -> np.ndarray:
        return np.arange(self.grasp_index + 1, self.n_waypoints)

    @property
    def object_grasp_m(self) -> np.ndarray:
        """The object's estimated position when the demonstrator grasped it (omega^o_grasp)."""
        return np.asarray(self.prior.obj.positions_m[self.grasp_index])


@dataclass(frozen=True, kw_only=True)
class Feedback:
    """What an explorer learns from one rollout of its plan.

    rewards: (M,) per plan waypoint, negative object distance to the demonstration (pixels when the rollout has
    pixels, else metres), bounded; object_error_m: (M,) the same distance in metres; holding: (M,) bool.
    """

    plan: Plan
    rewards: np.ndarray
    object_error_m: np.ndarray
    holding: np.ndarray
    object_lost: bool
    rollout: RolloutResult

    def __post_init__(self) -> None:
        m = len(self.plan)
        object.__setattr__(self, "rewards", as_array("Feedback.rewards", self.rewards, (m,)))
        object.__setattr__(self, "object_error_m", as_array("Feedback.object_error_m", self.object_error_m, (m,)))
        object.__setattr__(self, "holding", as_array("Feedback.holding", self.holding, (m,), dtype=bool))

    def held_at(self, row: int) -> bool:
        """The robot held the object at plan row ``row`` and never lost it."""
        return bool(self.holding[row]) and not self.object_lost

    def done_errors_m(
        self, track_m: np.ndarray, *, freeze_m: float, rest_m: float, errors_m: np.ndarray | None = None
    ) -> np.ndarray:
        """(M,) metres per plan row, what the done test compares with ``freeze_m``: ``errors_m`` (default
        ``object_error_m``), except where the demonstrated object rests. track_m: (N, 3) metres, the
        demonstration's object at the subtask's rows (``plan.index`` indexes it); it rests at a row within ``rest_m``
        of its height at row 0. There the value is the larger of ``errors_m`` and the height miss times
        freeze_m / rest_m, so a resting row passes only within ``rest_m`` of the demonstration's height: a pushed
        cup held 2 cm up is not where the demonstration left it (docs/decisions.md#split.rest_m). rest_m = 0: no
        rest test.
        """
        errors = np.asarray(self.object_error_m if errors_m is None else errors_m, dtype=np.float64)
        if rest_m <= 0:
            return errors
        demo_z = np.asarray(track_m, dtype=np.float64)[:, 2]
        want_z = demo_z[self.plan.index]
        # the rollout may be the whole plan, earlier subtasks' rows first: this plan's rows are its last M
        seen_z = np.asarray(self.rollout.object_positions_m, dtype=np.float64)[-len(self.plan) :, 2]
        miss = np.abs(seen_z - want_z) * (freeze_m / rest_m)
        return np.where(np.abs(want_z - demo_z[0]) <= rest_m, np.maximum(errors, miss), errors)

    def solved_from(self, row: int, freeze_m: float, *, track_m: np.ndarray | None = None, rest_m: float = 0.0) -> bool:
        """Held at ``row`` and the last row (where the object ends: the task's outcome) under the done test
        (``done_errors_m``: its object error under ``freeze_m`` metres and, with ``track_m`` and ``rest_m``, a
        resting object within ``rest_m`` of the demonstration's height): the test the explorers share for "this
        rollout did the task" (docs/decisions.md#task.full_plan_success).
        """
        if not self.held_at(row):
            return False
        if track_m is None:
            return bool(self.object_error_m[-1] < freeze_m)
        return bool(self.done_errors_m(track_m, freeze_m=freeze_m, rest_m=rest_m)[-1] < freeze_m)
