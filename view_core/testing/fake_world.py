"""An analytic stand-in for the simulated world, to test the learn loop's logic and the explorers without physics.

The cup is a point; a grasp succeeds when the gripper closes within a thin slab around it (like the Panda's
~6.5 x 1.5 x 9.5 cm success region); a near miss nudges the cup; a held cup follows the hand; a released cup drops
to the table under the hand. ``FakeWorld`` is a ``Robot`` and a ``Demonstrator``: it records scripted
demonstrations of pick, push and move (``chain=True``: a move followed by a second pick of the placed cup, two
subtasks), and it passes ``check_robot``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import ClassVar

import numpy as np
from pydantic import Field

from view_core.errors import RobotNotConnectedError, ShapeError
from view_core.interfaces import Demonstrator, Robot
from view_core.model import (
    Box,
    Camera,
    Demonstration,
    ObjectTrack,
    Plan,
    Prior,
    RolloutResult,
    Scene,
    TaskKind,
    TaskSpec,
    Trajectory,
)
from view_core.params import Params

__all__ = ["FakeWorld", "FakeWorldParams", "down_camera", "TABLE_Z", "HOME", "SLAB"]

#: the cup's centre height when it rests on the table, metres
TABLE_Z = 0.675
#: the hand's home position, metres
HOME = np.array([0.3, 0.0, 1.1])
HOME.setflags(write=False)
#: half-extents of the grasp success slab around the cup, metres (along the pads, across them, height)
SLAB = np.array([0.03, 0.0075, 0.045])
SLAB.setflags(write=False)
_TASKS = ("pick", "push", "move")
#: the cup as the fake camera draws it: a disc of this radius, metres, in this colour (the ``color`` detector's cup)
CUP_RADIUS_M = 0.03
CUP_RGB = (217, 20, 20)
#: with waypoint views, a closed grasp is lifted this far before its sample (the camera's grasp check), metres
GRASP_CHECK_M = 0.03
#: hand speed of the scripted demonstrations, m/s, and their sample period, s
_DEMO_SPEED_MPS = 0.4
_DEMO_PERIOD_S = 0.05


def down_camera() -> Camera:
    """A 640 x 480 camera 2 m up, looking straight down at the table around x = 0.5 m."""
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    T[:3, 3] = [0.5, 0.0, 2.0]
    return Camera(width_px=640, height_px=480, fx_px=600, fy_px=600, cx_px=320, cy_px=240, world_from_camera=T)


class FakeWorldParams(Params):
    """``FakeWorld``'s parameters."""

    chain: bool = Field(False, description="record a move followed by a second pick of the placed cup (2 subtasks)")


class FakeWorld(Robot, Demonstrator):
    """The point-cup world. ``executed`` counts the plans executed (the tests read it)."""

    Params: ClassVar[type[FakeWorldParams]] = FakeWorldParams

    def __init__(self, *, chain: bool = False) -> None:
        self.chain = FakeWorldParams(chain=chain).chain
        self._connected = False
        self._cup = np.array([0.5, 0.0, TABLE_Z])
        self._camera = down_camera()
        self._workspace = Box(lower=np.array([0.2, -0.4, 0.64]), upper=np.array([0.8, 0.4, 1.15]))
        self.executed = 0

    def _live(self, what: str) -> None:
        if not self._connected:
            raise RobotNotConnectedError(f"FakeWorld.{what}: the world is not connected; call connect() first")

    def connect(self) -> None:
        self._connected = True

    def close(self) -> None:
        self._connected = False

    def home(self) -> None:
        self._live("home")

    @property
    def camera(self) -> Camera:
        return self._camera

    @property
    def home_position_m(self) -> np.ndarray:
        return HOME.copy()

    @property
    def workspace(self) -> Box:
        return self._workspace

    def reset(self, *, seed: int | None = None, scene: Scene | None = None) -> None:
        """Put the cup where ``scene`` says (without one, where it was); nothing here is random."""
        self._live("reset")
        if scene is not None:
            self._cup = np.array(scene.object_position_m, dtype=float)

    def sample_scene(self, task: TaskKind, rng: np.random.Generator) -> Scene:
        """The cup uniform over x 0.4-0.6, y -0.2-0.2 m on the table."""
        return Scene(object_position_m=np.array([rng.uniform(0.4, 0.6), rng.uniform(-0.2, 0.2), TABLE_Z]))

    def _keyframes(
        self, task: TaskKind, cup: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, list[int], list[int], np.ndarray]:
        """(K, 3) waypoints, (K,) contact, (K,) gripper and the goal (3,) of ``task``'s script."""
        if task not in _TASKS:
            raise ShapeError(f"FakeWorld: task must be one of pick, push, move; got {task!r}")
        lift = cup + [0, 0, 0.15]
        if task == "pick":
            return np.array([HOME, cup, lift]), [0, 1, 1], [0, 1, 1], cup + [0, 0, 0.15]
        goal = cup + [rng.uniform(-0.1, 0.1), rng.choice([-1, 1]) * rng.uniform(0.12, 0.2), 0.0]
        if task == "push":
            return np.array([HOME, cup, goal]), [0, 1, 1], [0, 1, 1], goal
        apex = (cup + goal) / 2 + [0, 0, 0.15]
        if not self.chain:
            return np.array([HOME, cup, apex, goal]), [0, 1, 1, 1], [0, 1, 1, 0], goal
        above = goal + [0, 0, 0.12]
        final = goal + [0, 0, 0.15]
        way = np.array([HOME, cup, apex, goal, above, goal, final])
        return way, [0, 1, 1, 1, 0, 1, 1], [0, 1, 1, 0, 0, 1, 1], final

    def demonstrate(self, task: TaskKind, scene: Scene, rng: np.random.Generator) -> Demonstration:
        """A scripted demonstration sampled every 50 ms at 0.4 m/s; each keyframe is a sample."""
        cup = np.array(scene.object_position_m, dtype=float)
        way, contact_k, grip_k, goal = self._keyframes(task, cup, rng)
        seg = np.r_[0, np.cumsum(np.maximum(np.linalg.norm(np.diff(way, axis=0), axis=1) / _DEMO_SPEED_MPS, 0.1))]
        t = np.arange(0.0, seg[-1] + 1e-9, _DEMO_PERIOD_S)
        if t[-1] < seg[-1] - 1e-9:
            t = np.r_[t, seg[-1]]
        keys = np.searchsorted(t, seg - 1e-9)
        t[keys] = seg
        pos = np.stack([np.interp(t, seg, way[:, a]) for a in range(3)], axis=1)
        # a channel switches at its keyframe and holds until the next one
        seg_of = np.searchsorted(seg, t + 1e-9, side="right") - 1
        contact = np.asarray(contact_k, bool)[seg_of]
        gripper = np.asarray(grip_k, float)[seg_of]
        plan = Plan(positions_m=pos, gripper=gripper, index=np.arange(len(t)))
        roll = self._simulate(plan, cup)
        obj = ObjectTrack(
            tag="cup",
            times_s=t,
            positions_m=roll.object_positions_m,
            pixels=self._camera.project(roll.object_positions_m),
        )
        prior = Prior(hand=Trajectory(times_s=t, positions_m=pos, contact=contact, gripper=gripper), obj=obj)
        # the chained demonstration ends by lifting the placed cup again: judged as a pick
        kind: TaskKind = "pick" if self.chain else task
        spec = TaskSpec(kind=kind, goal_m=goal)
        return Demonstration(
            prior=prior, task=spec, scene=scene, keyframes=keys, true_waypoints_m=way, camera=self._camera
        )

    def _simulate(self, plan: Plan, cup: np.ndarray, *, grasp_check_m: float = 0.0) -> RolloutResult:
        cup = cup.copy()
        start = cup.copy()
        held = False
        offset = np.zeros(3)
        ee: list[np.ndarray] = []
        objs: list[np.ndarray] = []
        holding: list[bool] = []
        prev = 0.0
        for p, g in zip(plan.positions_m, plan.gripper, strict=True):
            p = self._workspace.clip(p)
            if g >= 0.5 and prev < 0.5:
                d = np.abs(p - cup)
                if np.all(d <= SLAB):
                    held, offset = True, cup - p
                elif np.all(d <= 0.06):
                    cup = cup + np.r_[np.sign(cup[:2] - p[:2]) * 0.01, 0.0]
                p = p + np.array([0.0, 0.0, grasp_check_m])  # the grasp check: the closed hand rises
            if held:
                cup = p + offset
                cup[2] = max(cup[2], TABLE_Z)
            if g < 0.5 and prev >= 0.5 and held:
                held = False
                cup = np.array([cup[0], cup[1], TABLE_Z])
            prev = float(g)
            ee.append(p)
            objs.append(cup.copy())
            holding.append(held)
        objs_a = np.array(objs)
        return RolloutResult(
            ee_positions_m=np.array(ee),
            object_positions_m=objs_a,
            object_pixels=self._camera.project(objs_a),
            holding=np.array(holding, dtype=bool),
            object_start_m=start,
            object_final_m=objs_a[-1],
            object_upright=True,
            sim_steps=10 * len(plan),
        )

    def execute(
        self, plan: Plan, *, render: bool = False, waypoint_frames: bool | Sequence[int] = False
    ) -> RolloutResult:
        """Visit ``plan`` (clipped into the workspace) from home; ``render`` is accepted and gives no frames;
        ``waypoint_frames`` draws the camera's view at each waypoint (``views``), a grasp checked by lifting the
        closed hand ``GRASP_CHECK_M`` before its sample.
        """
        self._live("execute")
        if not isinstance(plan, Plan):
            raise TypeError(f"FakeWorld.execute: expected a view_core Plan, got {type(plan).__name__}")
        self.executed += 1
        if not waypoint_frames:
            return self._simulate(plan, self._cup)
        result = self._simulate(plan, self._cup, grasp_check_m=GRASP_CHECK_M)
        rows = (
            np.arange(len(plan)) if waypoint_frames is True else np.unique(np.asarray(waypoint_frames, dtype=np.int64))
        )
        if rows.size and (rows[0] < 0 or rows[-1] >= len(plan)):
            raise ValueError(f"FakeWorld.execute: waypoint_frames rows must lie in [0, {len(plan)}), got {rows}")
        rgb, depth = self.views(result.object_positions_m[rows])
        return replace(result, view_rows=rows, waypoint_rgb=rgb, waypoint_depth_m=depth)

    def views(self, cups_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The down camera's view with the cup at each of ``cups_m`` (M, 3): (M, H, W, 3) uint8 and (M, H, W)
        float32 metres. A grey table, the cup a red disc of radius ``CUP_RADIUS_M`` whose depth is its top face,
        ``CUP_RADIUS_M`` above its centre (so a centre-behind-surface depth rule finds the centre).
        """
        cam = self._camera
        h, w = cam.height_px, cam.width_px
        z_cam = float(cam.world_from_camera[2, 3])
        rows, cols = np.mgrid[0:h, 0:w]
        m = cups_m.shape[0]
        rgb = np.full((m, h, w, 3), 128, dtype=np.uint8)
        depth = np.full((m, h, w), z_cam - (TABLE_Z - CUP_RADIUS_M), dtype=np.float32)
        px = cam.project(cups_m)
        for i in range(m):
            top = z_cam - (float(cups_m[i, 2]) + CUP_RADIUS_M)
            r_px = cam.fx_px * CUP_RADIUS_M / top
            disc = (cols + 0.5 - px[i, 0]) ** 2 + (rows + 0.5 - px[i, 1]) ** 2 <= r_px**2
            rgb[i][disc] = CUP_RGB
            depth[i][disc] = top
        return rgb, depth

    def __repr__(self) -> str:
        return f"FakeWorld(chain={self.chain})"
