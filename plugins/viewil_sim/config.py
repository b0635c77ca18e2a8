"""The simulated world's settings: one frozen, validated dataclass, so a world is a pure function of its config."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields

from view_core.errors import SpecError

__all__ = ["SimConfig", "TIME_STEP_S"]

#: physics step, seconds. Fixed: the IK cadence, the demo sample grid and the calibration in SIM-NOTES assume it.
TIME_STEP_S = 1.0 / 240.0


def _is_real(x: object) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    """Every knob of ``PandaWorld`` (its constructor takes exactly these keywords). Units are in the names.

    Motion (plan execution):
      speed_mps: Cartesian speed limit of the hand along each segment (0.4: the pick plan takes ~600 steps).
      ik_every_steps: IK is re-solved every Nth physics step along the path (4: same grasp outcomes as every step
        at ~half the cost, SIM-NOTES). ik_iterations: iterations per IK call.
      arm_position_gain: pybullet position-control gain of the arm joints (0.3 tracks a 0.4 m/s path within ~3 mm;
        pybullet's default 0.1 lags ~13 mm).
      max_segment_s: cap on one segment's duration; a farther waypoint is then reached faster than speed_mps.
    Grasping:
      finger_force_n: grip force per finger (>= 40 N holds the 0.15 kg cup; 10 N slips; 100 N tilts it; 60 N
        widens the grasp region by 1 grid point of 195, so 40 stays).
      finger_speed_mps: finger closing/opening speed (the Panda's 0.2 m/s).
      guard_force_n: a grasp's descent stops once the robot-cup contact normal force exceeds this (a finger or
        the palm on the rim), which keeps cups from being knocked over or flung (15 N: the same grasp region).
      pregrasp_height_m: a grasp is approached vertically from this far above it. retreat_height_m: after a release
        the hand rises this far, so the fingers do not drag the object. open_s: time given to opening fingers.
      close_s, close_min_s: closing fingers get at most close_s, and the grasp goes on once both have stopped (on
        the cup, or at their stop) but not before close_min_s (``Driver.close_fingers``).
      settle_s: the hand holds still this long after a release's retreat and after the last waypoint.
      carry_clearance_m: a held cup is carried at least this far above the table (the carry floor, see
        ``viewil_sim.rollout``); pressed onto the table while dragged, its base friction swings it about the pinch
        axis and tips it, so leaving a grasp below that floor the hand first rises straight to it.
      hold_force_n: least normal force on *each* finger for a two-finger pinch to count as holding.
    Cup (a cylinder, since pybullet_data's mug does not fit the 8 cm gripper) and table:
      cup_radius_m: 0.025, a 5 cm espresso/tea cup. A grasp succeeds only while neither open finger lands on the rim,
        i.e. the cup's half-width at the fingers stays inside the 4 cm half-opening. Grid sweep (dx +-4, dy +-3 in
        0.5 cm steps, dz +-3 cm from the cup's centre): r = 3 cm lifts 39/195, only |dy| <= 1 cm; r = 2.5 cm lifts
        57/195, |dy| <= 1 cm across the axis (dx = 0) and <= 1.5 cm at dx = +-2 cm; every dz of the sweep works.
      cup_height_m, cup_mass_kg, cup_friction (lateral friction, 1.0 calibrated; pybullet multiplies the two bodies'
        coefficients, so this is also the finger-pad friction).
      table_friction: 0.4, a smooth (laminate, varnished wood) table top under a ceramic cup. At pybullet's default
        1.0 a held cup dragged over the table pivots about the two finger contacts and tips: push demo plans run with
        small grasp/end offsets succeeded 44/72 at 1.0, 54/72 at 0.5, 61-66/72 at 0.4 (with r = 2.5 cm). It does not
        change grasping (same 57/195 sweep) and the cup still stands where it is set down.
    Camera (fixed RGB-D, looking at the table workspace from the far side of the table):
      image_width_px, image_height_px, camera_fov_deg (vertical), camera_eye_m, camera_target_m (base frame);
      render_hz: frame rate of ``execute(render=True)``.
    Demonstrations:
      demo_hz: recording rate (20 Hz as in the paper; must divide the 240 Hz physics rate);
      demo_samples: samples per demonstration (40 at 20 Hz: ~2 s);
      grasp_height_m: the scripted grasp point's height above the cup's centre (0.02: the palm clears the rim; a
        pinch higher up tips a pushed cup more often, one at 0 to 0.01 lets it slip and trail the hand 4-11 cm).
    """

    speed_mps: float = 0.4
    ik_every_steps: int = 4
    ik_iterations: int = 20
    arm_position_gain: float = 0.3
    max_segment_s: float = 3.0
    finger_force_n: float = 40.0
    finger_speed_mps: float = 0.2
    guard_force_n: float = 10.0
    pregrasp_height_m: float = 0.10
    retreat_height_m: float = 0.10
    close_s: float = 0.5
    close_min_s: float = 0.1
    open_s: float = 0.25
    settle_s: float = 0.25
    carry_clearance_m: float = 0.005
    hold_force_n: float = 1.0
    cup_radius_m: float = 0.025
    cup_height_m: float = 0.10
    cup_mass_kg: float = 0.15
    cup_friction: float = 1.0
    table_friction: float = 0.4
    image_width_px: int = 320
    image_height_px: int = 240
    camera_fov_deg: float = 50.0
    camera_eye_m: tuple[float, float, float] = (1.25, 0.0, 0.80)
    camera_target_m: tuple[float, float, float] = (0.5, 0.0, 0.12)
    render_hz: float = 10.0
    demo_hz: float = 20.0
    demo_samples: int = 40
    grasp_height_m: float = 0.02

    def __post_init__(self) -> None:
        ints = {"ik_every_steps", "ik_iterations", "image_width_px", "image_height_px", "demo_samples"}
        vectors = {"camera_eye_m", "camera_target_m"}
        non_negative = {
            "guard_force_n",
            "pregrasp_height_m",
            "retreat_height_m",
            "settle_s",
            "grasp_height_m",
            "carry_clearance_m",
            "close_min_s",
        }
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in vectors:
                ok = isinstance(value, tuple | list) and len(value) == 3 and all(_is_real(v) for v in value)
                if not ok or not all(math.isfinite(v) for v in value):
                    raise SpecError(
                        f"SimConfig.{f.name}: expected 3 finite numbers (metres), got {value!r}", key=f.name
                    )
                object.__setattr__(self, f.name, tuple(float(v) for v in value))
            elif f.name in ints:
                if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < 1:
                    raise SpecError(f"SimConfig.{f.name}: expected an integer >= 1, got {value!r}", key=f.name)
            else:
                lowest = "0" if f.name in non_negative else "> 0"
                ok = _is_real(value) and math.isfinite(value) and (value >= 0 if f.name in non_negative else value > 0)
                if not ok:
                    raise SpecError(f"SimConfig.{f.name}: expected a finite number {lowest}, got {value!r}", key=f.name)
        steps = 1.0 / TIME_STEP_S / self.demo_hz
        if abs(steps - round(steps)) > 1e-9:
            raise SpecError(
                f"SimConfig.demo_hz: must divide the 240 Hz physics rate (e.g. 10, 20, 30), got {self.demo_hz!r}",
                key="demo_hz",
            )
        if self.close_min_s > self.close_s:
            raise SpecError(
                f"SimConfig.close_min_s: expected <= close_s ({self.close_s}), got {self.close_min_s}",
                key="close_min_s",
            )
        if self.demo_samples < 20:
            raise SpecError(
                f"SimConfig.demo_samples: expected >= 20 (room for every segment), got {self.demo_samples}",
                key="demo_samples",
            )
        if not 0.0 < self.camera_fov_deg < 170.0:
            raise SpecError(
                f"SimConfig.camera_fov_deg: expected a field of view in (0, 170) degrees, got {self.camera_fov_deg}",
                key="camera_fov_deg",
            )
        if 2 * self.cup_radius_m >= 0.078:
            raise SpecError(
                f"SimConfig.cup_radius_m: the Panda opens 8 cm; expected a radius < 0.039 m, got {self.cup_radius_m}",
                key="cup_radius_m",
            )

    @property
    def demo_steps_per_sample(self) -> int:
        """Physics steps between two demonstration samples (12 at 20 Hz)."""
        return round(1.0 / TIME_STEP_S / self.demo_hz)

    @property
    def cup_rest_z_m(self) -> float:
        """The cup's base (centre) height when it stands on the table, whose top is z = 0."""
        return self.cup_height_m / 2.0
