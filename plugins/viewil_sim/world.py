"""``PandaWorld``: the simulated Franka Panda, table and cup, as a viewil Robot and Demonstrator."""

from __future__ import annotations

import hashlib
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from view_core.demo_record import HumanDemo, HumanDemoRecorder
from view_core.errors import RobotNotConnectedError, ShapeError
from view_core.interfaces import Demonstrator, Robot
from view_core.model import Box, Camera, Demonstration, Plan, RolloutResult, Scene, TaskKind
from viewil_sim.camera import CameraRig
from viewil_sim.config import SimConfig
from viewil_sim.demos import CUP_REGION, make_script, record
from viewil_sim.rollout import execute_plan
from viewil_sim.stage import ObjectState, Stage

__all__ = ["PandaWorld", "WORKSPACE_LOWER_M", "WORKSPACE_UPPER_M", "HOME_POSITION_M", "DEFAULT_CUP_XY_M"]

#: reachable top-down hand positions over the table, metres (table top z = 0); below z = 0.01 the fingers hit the
#: table (docs/decisions.md#sim.workspace)
WORKSPACE_LOWER_M = (0.30, -0.32, 0.01)
WORKSPACE_UPPER_M = (0.68, 0.32, 0.40)
#: the grasp target at the ready joints (measured once; ``home_position_m`` is this, independent of a connection)
HOME_POSITION_M = (0.30689, 0.0, 0.48528)
DEFAULT_CUP_XY_M = (0.5, 0.0)
_TASKS = ("pick", "push", "move")


class PandaWorld(Robot, Demonstrator, HumanDemoRecorder):
    """A Panda on a table with a red cup, in a headless pybullet client of its own (never the global one).

    Lifecycle: ``connect()`` builds the world once (and puts the cup at ``DEFAULT_CUP_XY_M``); ``reset(scene=)``
    returns the arm home and re-loads the cup where the scene says; ``execute(plan)`` runs a plan
    (``viewil_sim.rollout`` documents exactly how); ``close()`` is safe twice. Use before ``connect()`` (or after
    ``close()``) raises RobotNotConnectedError. The simulation is deterministic: the same scene and plan give
    bit-identical results whatever ran before.

    ``record_human`` renders a gloved demonstrator's hand doing a task in a world of its own, without the robot
    (``viewil_sim.human``); it needs no ``connect()`` and leaves this world as it was.

    Parameters: ``viewil_sim.config.SimConfig`` (speed_mps=0.4, ik_every_steps=4, finger_force_n=40,
    guard_force_n=10, image_width_px=320, image_height_px=240, ...). Construction does no I/O.
    """

    Params = SimConfig

    def __init__(self, **params: Any) -> None:
        self.config = SimConfig.parse(self, params)
        cfg = self.config
        self._rig = CameraRig(
            width_px=cfg.image_width_px,
            height_px=cfg.image_height_px,
            fov_deg=cfg.camera_fov_deg,
            eye_m=cfg.camera_eye_m,
            target_m=cfg.camera_target_m,
        )
        self._workspace = Box(lower=np.array(WORKSPACE_LOWER_M), upper=np.array(WORKSPACE_UPPER_M))
        self._stage: Stage | None = None
        self._scene = self.default_scene()

    # lifecycle -------------------------------------------------------------------------------------------------
    def connect(self) -> None:
        """Start the pybullet client and build the scene (idempotent)."""
        if self._stage is None:
            self._stage = Stage(self.config, self._rig)
            self._scene = self.default_scene()
            self._place(self._scene)

    def close(self) -> None:
        """Disconnect and delete the generated cup URDF. Safe to call twice."""
        stage, self._stage = self._stage, None
        if stage is not None:
            stage.close()

    def _live(self, what: str) -> Stage:
        if self._stage is None:
            raise RobotNotConnectedError(f"PandaWorld.{what}: the simulation is not running; call connect() first")
        return self._stage

    def _place(self, scene: Scene) -> None:
        assert self._stage is not None
        self._stage.place(scene.object_position_m, scene.object_yaw_rad, scene.others)

    def reset(self, *, seed: int | None = None, scene: Scene | None = None) -> None:
        """Arm home, fingers open, a freshly loaded cup standing on the table at ``scene``'s x, y (its z is
        ignored: the cup always stands on the table) and ``scene.others`` loaded fresh as dynamic bodies where the
        scene puts them (the last reset's removed) or, without a scene, all where the last reset put them.

        ``seed`` is accepted for the Robot interface; nothing here is random, so it changes nothing.
        """
        self._live("reset")
        if scene is not None:
            self._scene = scene
        self._place(self._scene)

    def home(self) -> None:
        """Put the arm at its ready pose with the fingers open (a joint reset: the cup stays where it is)."""
        self._live("home").arm.reset()

    # properties ------------------------------------------------------------------------------------------------
    @property
    def camera(self) -> Camera:
        """The fixed RGB-D camera (320 x 240 by default) looking at the table from its far side."""
        return self._rig.camera

    @property
    def home_position_m(self) -> np.ndarray:
        """(3,) the end effector at the ready pose, metres (base frame, table top at z = 0)."""
        return np.array(HOME_POSITION_M)

    @property
    def workspace(self) -> Box:
        """Where waypoints may go: x 0.30-0.68, y -0.32-0.32, z 0.01-0.40 m. ``execute`` clips waypoints into it."""
        return self._workspace

    @property
    def scene(self) -> Scene:
        """The scene the last reset set up."""
        return self._scene

    def default_scene(self) -> Scene:
        """The cup at ``DEFAULT_CUP_XY_M`` standing on the table."""
        x, y = DEFAULT_CUP_XY_M
        return Scene(object_position_m=np.array([x, y, self.config.cup_rest_z_m]))

    # acting ----------------------------------------------------------------------------------------------------
    def execute(
        self, plan: Plan, *, render: bool = False, waypoint_frames: bool | Sequence[int] = False
    ) -> RolloutResult:
        """Run ``plan`` from the current state (home after a reset). Waypoints outside ``workspace`` are clipped
        into it (``info["clipped"]`` marks them); each segment takes at most ``max_segment_s``.

        ``holding[i]``: at waypoint i both fingers press the cup (>= ``hold_force_n`` each) with its centre within their
        reach (``Stage.holding``); at the row after a grasp that means the cup moved with the hand. ``frames``: at
        ``render_hz`` when ``render``; ``waypoint_rgb`` / ``waypoint_depth_m``: the camera's view with each waypoint's
        sample (``view_rows``: every row for True, or the rows listed). ``info`` also lists ``guard_stops`` (grasp rows
        whose descent the contact guard cut short), ``final_tilt_deg`` and ``final_holding`` (after settling).
        """
        stage = self._live("execute")
        if not isinstance(plan, Plan):
            raise ShapeError(f"PandaWorld.execute: expected a view_core Plan, got {type(plan).__name__}")
        return execute_plan(stage, plan, self._workspace, render=render, waypoint_frames=waypoint_frames)

    def hand_position_m(self) -> np.ndarray:
        """(3,) where the end effector is now, metres."""
        return self._live("hand_position_m").arm.ee_position()

    def observe(self) -> ObjectState:
        """The cup's state now: position, tilt, upright, lost, held."""
        return self._live("observe").observe()

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """The camera's view now: rgb (H, W, 3) uint8 and depth (H, W) float32, metres along the optical axis."""
        return self._live("render").render()

    def time_bare_physics(self, n_steps: int) -> float:
        """Wall seconds to step the current scene ``n_steps`` times with no control, IK or readouts.

        Resets the scene before and after, so it neither depends on nor disturbs what ran before.
        """
        if not isinstance(n_steps, int | np.integer) or n_steps < 0:
            raise ShapeError(f"time_bare_physics.n_steps: expected an integer >= 0, got {n_steps!r}")
        stage = self._live("time_bare_physics")
        self._place(self._scene)
        t0 = time.perf_counter()
        stage.bare_steps(int(n_steps))
        elapsed = time.perf_counter() - t0
        self._place(self._scene)
        return elapsed

    # demonstrating ---------------------------------------------------------------------------------------------
    def sample_scene(self, task: TaskKind, rng: np.random.Generator) -> Scene:
        """The cup uniform over x 0.40-0.60, y -0.20-0.20 m, standing on the table.

        The same region serves every task: from anywhere in it the start, the grasp and goals 10-30 cm away stay
        reachable (docs/decisions.md#sim.cup_region).
        """
        if task not in _TASKS:
            raise ShapeError(f"sample_scene: task must be one of pick, push, move; got {task!r}")
        x0, x1, y0, y1 = CUP_REGION
        x = rng.uniform(x0, x1)
        y = rng.uniform(y0, y1)
        return Scene(object_position_m=np.array([x, y, self.config.cup_rest_z_m]))

    def demonstrate(self, task: TaskKind, scene: Scene, rng: np.random.Generator) -> Demonstration:
        """Reset to ``scene`` and record a scripted demonstration of ``task`` by this arm (``viewil_sim.demos``).

        Afterwards the world is left as the demonstration ended (``observe()`` shows the outcome); reset before
        executing plans.
        """
        if task not in _TASKS:
            raise ShapeError(f"demonstrate: task must be one of pick, push, move; got {task!r}")
        stage = self._live("demonstrate")
        self.reset(scene=scene)
        cup = np.array([scene.object_position_m[0], scene.object_position_m[1], self.config.cup_rest_z_m])
        grasp_z = self.config.cup_rest_z_m + self.config.grasp_height_m
        script = make_script(task, cup, grasp_z_m=grasp_z, workspace=self._workspace, rng=rng)
        return record(stage, script, scene)

    # human demonstrations ----------------------------------------------------------------------------------------
    def recording_signature(self) -> str:
        """A digest of this package's sources and assets and of its configuration: a change to the hand, the
        clutter, the renderer or the scene is a new signature, so cached recordings of older code are not reused.
        """
        root = Path(__file__).resolve().parent
        digest = hashlib.sha256(self.config.model_dump_json().encode())
        for file in sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in (".py", ".urdf", ".obj")):
            digest.update(file.relative_to(root).as_posix().encode())
            digest.update(file.read_bytes())
        return digest.hexdigest()[:16]

    def record_human(self, demo: HumanDemo, out_dir: str | Path) -> Path:
        """A gloved hand doing ``demo.task`` among ``demo.clutter`` distractors, from this world's fixed camera pose
        (``viewil_sim.human``): a viewil-rgbd recording plus scene.json and truth.json in ``out_dir``.

        demo.renderer: "auto" (pybullet's EGL plugin, falling back to the tiny renderer with a warning), "egl" or
        "tiny". demo.workers: processes that draw the frames (``viewil_sim.human.record_human``; the same files
        whichever).
        """
        from viewil_sim.human import record_human

        if demo.renderer not in ("auto", "egl", "tiny"):
            raise ShapeError(f"record_human: renderer must be auto, egl or tiny; got {demo.renderer!r}")
        return record_human(self.config, demo, out_dir=out_dir, workspace=self._workspace, workers=demo.workers)
