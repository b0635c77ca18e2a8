"""The live pybullet scene: built once per ``connect()``, reset between rollouts, read by rollouts and demos.

Frame: the robot base is the world origin and the table top is z = 0 (pybullet_data's table, rotated 90 degrees
about z and lowered by its 0.625 m height), so pybullet's world coordinates *are* the base-frame coordinates that
viewil's data model uses. The table top spans x in [0, 1], y in [-0.75, 0.75].
"""

from __future__ import annotations

import math
import shutil
import tempfile
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from view_core.model import SceneObject
from viewil_sim.arm_mesh import write_low_poly_panda
from viewil_sim.camera import FAR_M, NEAR_M, CameraRig
from viewil_sim.clutter import load, object_spec
from viewil_sim.config import TIME_STEP_S, SimConfig
from viewil_sim.control import Driver
from viewil_sim.cup import CupSpec, CupState, read_cup
from viewil_sim.floor import visible_tiles, write_floor
from viewil_sim.layers import LayeredCamera
from viewil_sim.panda import PandaArm
from viewil_sim.prefix import PrefixCache
from viewil_sim.renderer import FrameGrabber

__all__ = ["Stage", "ObjectState", "TABLE_HEIGHT_M", "TABLE_TOP_M", "UPRIGHT_DEG"]

TABLE_HEIGHT_M = 0.625
#: the table top's rectangle (x0, x1, y0, y1) and height, base frame, metres, as loaded here
TABLE_TOP_M = (0.0, 1.0, -0.75, 0.75, 0.0)
#: the cup counts as upright when its axis is within this angle of vertical
UPRIGHT_DEG = 20.0
#: below the table top by more than this, the cup has fallen off; above this height it was flung
_FALLEN_Z_M = -0.05
_FLUNG_Z_M = 1.0
#: a pinch holds the cup when its centre lies within the fingers' reach of the grasp point: horizontally within
#: radius + this, vertically within half its height + this (sized to the fingertips: docs/decisions.md#sim.hold_slack_m)
_HOLD_SLACK_M = 0.015
#: pybullet loads a URDF cylinder as a convex hull whose collision margin makes it rest this far above its nominal
#: height; spawning it there keeps it from popping up in the first steps (docs/decisions.md#sim.spawn_clearance_m)
_SPAWN_CLEARANCE_M = 0.001


@dataclass(frozen=True, kw_only=True)
class ObjectState:
    """The cup right now. position_m: (3,) centre, metres, base frame; tilt_deg: axis from vertical;
    upright: tilt <= 20 deg; lost: off the table area, fallen below or flung above it; held: a firm two-finger pinch
    with the cup between the fingers (see ``Stage.holding``).
    """

    position_m: np.ndarray
    tilt_deg: float
    upright: bool
    lost: bool
    held: bool


class Stage:
    """One pybullet world: plane, table, Panda, the cup and the scene's other objects (removed and re-loaded at
    every reset).

    What the robot camera draws is cheaper than pybullet_data's models and the same physics: the floor cut to the
    tiles it can see, the arm's visual meshes simplified, and with the tiny renderer the still floor and table drawn
    once under the moving arm, cup and other objects (``layers``; a body added to the stage must be tracked there too).
    """

    def __init__(self, cfg: SimConfig, rig: CameraRig) -> None:
        try:
            import pybullet
            import pybullet_data
            from pybullet_utils.bullet_client import BulletClient
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError(
                f"the simulated world needs pybullet ({exc}): pip install 'viewil[sim]'", name=exc.name
            ) from exc

        self.cfg = cfg
        self.rig = rig
        self.cup_spec = CupSpec(
            radius_m=cfg.cup_radius_m, height_m=cfg.cup_height_m, mass_kg=cfg.cup_mass_kg, friction=cfg.cup_friction
        )
        # the generated URDF lives as long as the stage: removed by close(), or silently when the stage is collected
        folder = tempfile.mkdtemp(prefix="viewil_sim_")
        self._cleanup = weakref.finalize(self, shutil.rmtree, folder, ignore_errors=True)
        self._folder = Path(folder)
        self._cup_urdf = str(self.cup_spec.write(folder))
        c = BulletClient(connection_mode=pybullet.DIRECT)
        self.client = c
        c.setAdditionalSearchPath(pybullet_data.getDataPath())
        c.setGravity(0.0, 0.0, -9.81)
        c.setTimeStep(TIME_STEP_S)
        # the EGL plugin draws only the bodies loaded after it: open the renderer first
        self.grabber = FrameGrabber(client=c, rig=rig, choice=cfg.renderer) if cfg.renderer != "tiny" else None
        # what the robot camera draws of the floor and the arm; loaded in the same order with the same collision
        # shapes, so the physics is that of pybullet_data's models (docs/decisions.md#sim.floor_tiles,
        # docs/decisions.md#sim.arm_visual_cell_m)
        data = pybullet_data.getDataPath()
        plane = "plane.urdf"
        if cfg.floor_tile_m > 0:
            tiles = visible_tiles(
                rig.camera,
                floor_z_m=-TABLE_HEIGHT_M,
                table_top_m=TABLE_TOP_M,
                tile_m=cfg.floor_tile_m,
                near_m=NEAR_M,
                far_m=FAR_M,
            )
            plane = str(write_floor(data, folder, tiles, cfg.floor_tile_m))
        panda = "franka_panda/panda.urdf"
        if cfg.arm_visual_cell_m > 0:
            links = cfg.arm_link_visual_cell_m or None
            panda = str(write_low_poly_panda(data, folder, cfg.arm_visual_cell_m, link_cell_m=links))
        c.loadURDF(plane, [0.0, 0.0, -TABLE_HEIGHT_M])
        self.table = c.loadURDF(
            "table/table.urdf",
            [0.5, 0.0, -TABLE_HEIGHT_M],
            c.getQuaternionFromEuler([0.0, 0.0, math.pi / 2]),
            useFixedBase=True,
        )
        c.changeDynamics(self.table, -1, lateralFriction=cfg.table_friction)
        # the still layer is drawn now, before the arm and the cup (docs/decisions.md#sim.camera_layers)
        self.layers = LayeredCamera(c, rig, data_path=data) if self.grabber is None and cfg.camera_layers else None
        lo, hi = c.getAABB(self.table)
        self.table_xy = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
        robot = c.loadURDF(panda, [0.0, 0.0, 0.0], useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        if self.layers is not None:
            self.layers.add_arm(panda, robot)
        self.arm = PandaArm(
            c,
            robot,
            ik_iterations=cfg.ik_iterations,
            position_gain=cfg.arm_position_gain,
            finger_force_n=cfg.finger_force_n,
            finger_speed_mps=cfg.finger_speed_mps,
        )
        self.driver = Driver(
            c, self.arm, every=cfg.ik_every_steps, speed_mps=cfg.speed_mps, max_segment_s=cfg.max_segment_s
        )
        self.prefixes = PrefixCache(c)  # snapshots part-way through plans, for plans sharing first rows
        self.cup: int | None = None
        self.others: list[int] = []  # bodies of the scene's other objects, in load order
        self._shapes: dict[tuple[Any, ...], tuple[int, int]] = {}  # their shapes, kept across resets (clutter.load)

    def place(self, position_m: np.ndarray, yaw_rad: float, others: Sequence[SceneObject] = ()) -> None:
        """Arm to the ready pose, a freshly loaded cup standing on the table at ``position_m``'s x, y, and
        ``others`` (distractors, another target) loaded fresh where they stood in the recording, dynamic.

        Re-loading (rather than moving) the objects is what makes rollouts history-free: resetting poses alone
        leaves solver state behind (docs/decisions.md#sim.cup_reload); the last reset's bodies are all removed,
        newest first, so the bodies that stay keep their order (docs/decisions.md#sim.scene_others). pybullet sorts
        its overlapping pairs: otherwise their order, and so the physics, depends on what ran before (with others,
        or after a restored snapshot: docs/decisions.md#sim.sorted_pairs). The snapshots are kept if the scene is
        the last one's (``prefixes``).
        """
        c = self.client
        c.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
        for body in reversed(self.others):
            c.removeBody(body)
        self.others = []
        if self.cup is not None:
            c.removeBody(self.cup)
        self.arm.reset()
        pos = [float(position_m[0]), float(position_m[1]), self.cfg.cup_rest_z_m + _SPAWN_CLEARANCE_M]
        self.cup = c.loadURDF(self._cup_urdf, pos, c.getQuaternionFromEuler([0.0, 0.0, float(yaw_rad)]))
        specs = [object_spec(o) for o in others]
        self.others = [load(c, spec, self._folder, cup=self.cup_spec, shapes=self._shapes) for spec in specs]
        if self.layers is not None:
            self.layers.track_cup(self._cup_urdf, self.cup)
            self.layers.track_others(specs, self.others, self._folder, cup=self.cup_spec)
        self.driver.steps = 0
        self.prefixes.scene((pos, float(yaw_rad), tuple(specs)), (self.cup, *self.others))

    def cup_state(self) -> CupState:
        assert self.cup is not None, "Stage.place() loads the cup"
        return read_cup(self.client, self.cup)

    def holding(self, state: CupState | None = None) -> bool:
        """A firm pinch: each finger presses the cup with >= ``hold_force_n`` and the cup's centre lies within the
        fingers' reach of the grasp point (radius + 1.5 cm horizontally, half its height + 1.5 cm vertically).

        Read at a waypoint after the grasp this also says the cup moved with the hand: it is still pinched wherever
        the hand went. At the grasp waypoint itself it only says the fingers closed on the cup (a pinch of the rim
        counts there, and shows as not holding once the hand moves on without the cup).
        """
        assert self.cup is not None, "Stage.place() loads the cup"
        left, right = self.arm.finger_forces(self.cup)
        if min(left, right) < self.cfg.hold_force_n:
            return False
        st = state if state is not None else self.cup_state()
        d = st.position_m - self.arm.ee_position()
        return bool(
            math.hypot(d[0], d[1]) <= self.cfg.cup_radius_m + _HOLD_SLACK_M
            and abs(d[2]) <= self.cfg.cup_height_m / 2 + _HOLD_SLACK_M
        )

    def lost(self, position_m: np.ndarray) -> bool:
        """Off the table top's area, fallen well below its surface, or flung far above it."""
        x, y, z = (float(v) for v in position_m)
        x0, x1, y0, y1 = self.table_xy
        return not (x0 <= x <= x1 and y0 <= y <= y1 and _FALLEN_Z_M <= z <= _FLUNG_Z_M)

    def observe(self) -> ObjectState:
        st = self.cup_state()
        return ObjectState(
            position_m=st.position_m,
            tilt_deg=st.tilt_deg,
            upright=st.tilt_deg <= UPRIGHT_DEG,
            lost=self.lost(st.position_m),
            held=self.holding(st),
        )

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """The camera's view: rgb (H, W, 3) uint8, depth (H, W) float32 metres, by ``SimConfig.renderer``."""
        if self.grabber is not None:
            rgb, depth, _ = self.grabber.grab()
            return rgb, depth
        if self.layers is not None:
            return self.layers.render()
        return self.rig.render(self.client)

    def close(self) -> None:
        self.prefixes.clear()
        if self.grabber is not None:
            self.grabber.close()
        if self.layers is not None:
            self.layers.close()
        self.client.disconnect()
        self._cleanup()

    def bare_steps(self, n_steps: int) -> None:
        """Step the physics ``n_steps`` times with nothing else: the cost floor of a rollout."""
        step = self.client.stepSimulation
        for _ in range(n_steps):
            step()
