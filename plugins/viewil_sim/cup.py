"""The manipulated object: a red solid cylinder ("cup"), generated as URDF from its dimensions.

A cylinder rather than pybullet_data's mug, which does not fit the Panda's 8 cm opening
(docs/decisions.md#sim.cup_shape). The defaults are ``SimConfig``'s calibrated graspable cup, a 5 cm espresso cup
(docs/decisions.md#sim.cup_radius_m, docs/decisions.md#sim.cup_friction). Its base position is its centre
(inertial origin = mesh origin), so it rests at z = height / 2 on the table top (z = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CupSpec", "CupState", "read_cup"]

TAG = "cup"


@dataclass(frozen=True, kw_only=True)
class CupSpec:
    """radius_m, height_m: cylinder size, metres; mass_kg; friction: lateral friction; rgba: colour, (4,) in [0, 1]."""

    radius_m: float = 0.025
    height_m: float = 0.10
    mass_kg: float = 0.15
    friction: float = 1.0
    rgba: tuple[float, float, float, float] = (0.85, 0.08, 0.08, 1.0)

    def urdf(self) -> str:
        """The URDF text: a solid cylinder's inertia about its centre, the friction in a <contact> block."""
        m, r, h = self.mass_kg, self.radius_m, self.height_m
        ixx = m * (3 * r * r + h * h) / 12.0
        izz = m * r * r / 2.0
        rgba = " ".join(f"{v:g}" for v in self.rgba)
        return f"""<?xml version="1.0"?>
<robot name="{TAG}">
  <link name="{TAG}">
    <contact>
      <lateral_friction value="{self.friction:g}"/>
      <spinning_friction value="0.001"/>
      <rolling_friction value="0.0"/>
    </contact>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="{m:g}"/>
      <inertia ixx="{ixx:.9g}" ixy="0" ixz="0" iyy="{ixx:.9g}" iyz="0" izz="{izz:.9g}"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="{r:g}" length="{h:g}"/></geometry>
      <material name="{TAG}_colour"><color rgba="{rgba}"/></material>
    </visual>
    <collision>
      <geometry><cylinder radius="{r:g}" length="{h:g}"/></geometry>
    </collision>
  </link>
</robot>
"""

    def write(self, folder: str | Path) -> Path:
        """Write ``cup.urdf`` into ``folder`` and return its path."""
        path = Path(folder) / f"{TAG}.urdf"
        path.write_text(self.urdf(), encoding="utf-8")
        return path


@dataclass(frozen=True, kw_only=True)
class CupState:
    """position_m: (3,) the centre, metres; tilt_deg: angle of the cup's axis from vertical."""

    position_m: np.ndarray
    tilt_deg: float


def read_cup(client: Any, body: int) -> CupState:
    """The cup's current pose."""
    pos, orn = client.getBasePositionAndOrientation(body)
    m = client.getMatrixFromQuaternion(orn)  # row-major 3x3; m[8] is the axis' z component
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, m[8]))))
    return CupState(position_m=np.array(pos, dtype=np.float64), tilt_deg=tilt)
