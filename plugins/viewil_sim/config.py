"""The simulated world's settings: one frozen, validated dataclass, so a world is a pure function of its config."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from view_core.params import Params

__all__ = ["SimConfig", "TIME_STEP_S"]

#: physics step, seconds. Fixed: the IK cadence, the demo sample grid and the calibration in SIM-NOTES assume it.
TIME_STEP_S = 1.0 / 240.0

Vec3 = tuple[float, float, float]


class SimConfig(Params):
    """Every knob of ``PandaWorld`` (its constructor takes exactly these keywords). Units are in the names.

    The measured reason behind each default is in docs/decisions.md (``sim.*``); ``viewil_sim.rollout`` says how a
    plan is executed with them.
    """

    # motion (plan execution)
    speed_mps: float = Field(0.4, gt=0, description="Cartesian speed limit of the hand along each segment")
    ik_every_steps: int = Field(4, ge=1, description="IK is re-solved every Nth physics step along the path")
    ik_iterations: int = Field(20, ge=1, description="iterations per IK call")
    arm_position_gain: float = Field(0.3, gt=0, description="position-control gain of the arm joints")
    max_segment_s: float = Field(3.0, gt=0, description="cap on one segment's duration, s")
    # grasping
    finger_force_n: float = Field(40.0, gt=0, description="grip force per finger")
    finger_speed_mps: float = Field(0.2, gt=0, description="finger closing/opening speed")
    guard_force_n: float = Field(10.0, ge=0, description="a grasp's descent stops above this contact force")
    pregrasp_height_m: float = Field(0.10, ge=0, description="a grasp is approached vertically from this far above")
    retreat_height_m: float = Field(0.10, ge=0, description="after a release the hand rises this far")
    close_s: float = Field(0.5, gt=0, description="most time given to closing fingers")
    close_min_s: float = Field(0.1, ge=0, description="least time given to closing fingers (<= close_s)")
    open_s: float = Field(0.25, gt=0, description="time given to opening fingers")
    settle_s: float = Field(0.25, ge=0, description="hold still after a release's retreat and after the last waypoint")
    carry_clearance_m: float = Field(0.005, ge=0, description="a held cup is carried at least this far above the table")
    place_before_release: bool = Field(
        True, description="a release first lowers the held cup straight down to the carry floor, then opens"
    )
    hold_force_n: float = Field(1.0, gt=0, description="least normal force on each finger for a pinch to hold")
    blocked_opening_m: float = Field(
        0.005, gt=0, lt=0.08, description="the gripper senses an object when its closed fingers stay this far apart"
    )
    grasp_check_m: float = Field(
        0.03, ge=0, le=0.2, description="with waypoint views, a closed grasp is lifted this far before its sample"
    )
    # cup and table
    cup_radius_m: float = Field(0.025, gt=0, lt=0.039, description="the cup's radius (the Panda opens 8 cm)")
    cup_height_m: float = Field(0.10, gt=0, description="the cup's height")
    cup_mass_kg: float = Field(0.15, gt=0, description="the cup's mass")
    cup_friction: float = Field(1.0, gt=0, description="lateral friction of the cup (and of the finger pads)")
    table_friction: float = Field(0.4, gt=0, description="lateral friction of the table top")
    # camera (fixed RGB-D, looking at the table from its far side)
    image_width_px: int = Field(320, ge=1, description="rendered image width")
    image_height_px: int = Field(240, ge=1, description="rendered image height")
    camera_fov_deg: float = Field(50.0, gt=0, lt=170, description="vertical field of view")
    camera_eye_m: Vec3 = Field((1.25, 0.0, 0.80), description="camera position, base frame")
    camera_target_m: Vec3 = Field((0.5, 0.0, 0.12), description="point the camera looks at, base frame")
    render_hz: float = Field(10.0, gt=0, description="frame rate of execute(render=True)")
    arm_visual_cell_m: float = Field(
        0.012, ge=0, le=0.05, description="the robot camera draws the arm simplified to this cell (0: as pybullet_data)"
    )
    arm_link_visual_cell_m: float = Field(
        0.03, ge=0, le=0.05, description="... and its shoulder to forearm (link1-5) to this one (0: arm_visual_cell_m)"
    )
    camera_layers: bool = Field(
        True, description="the tiny renderer draws the still table and floor once, the arm and cup every view"
    )
    floor_tile_m: float = Field(
        0.25, ge=0, le=10.0, description="the robot camera draws the floor tiles it can see, this size (0: all of it)"
    )
    renderer: Literal["tiny", "auto", "egl"] = Field(
        "tiny",
        description="the robot camera's renderer: tiny (CPU), egl (pybullet's EGL plugin), auto (EGL where it loads)",
    )
    # demonstrations
    demo_hz: float = Field(20.0, gt=0, description="recording rate; must divide the 240 Hz physics rate")
    demo_samples: int = Field(40, ge=20, description="samples per demonstration (room for every segment)")
    grasp_height_m: float = Field(0.02, ge=0, description="the scripted grasp point's height above the cup's centre")

    @model_validator(mode="after")
    def _consistent(self) -> SimConfig:
        steps = 1.0 / TIME_STEP_S / self.demo_hz
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"demo_hz must divide the 240 Hz physics rate (e.g. 10, 20, 30), got {self.demo_hz!r}")
        if self.close_min_s > self.close_s:
            raise ValueError(f"close_min_s ({self.close_min_s}) must be <= close_s ({self.close_s})")
        return self

    @property
    def demo_steps_per_sample(self) -> int:
        """Physics steps between two demonstration samples (12 at 20 Hz)."""
        return round(1.0 / TIME_STEP_S / self.demo_hz)

    @property
    def cup_rest_z_m(self) -> float:
        """The cup's base (centre) height when it stands on the table, whose top is z = 0."""
        return self.cup_height_m / 2.0
