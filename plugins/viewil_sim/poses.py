"""A world's pose as one vector: what a renderer needs to draw a frame again, in this client or in another one.

``PoseLayout.of(client)`` lists every body (in body-id order) and its movable joints. ``capture`` reads the pose
vector, ``apply`` puts a client's bodies there (``resetBasePositionAndOrientation``, ``resetJointState``); nothing is
stepped, so a frame drawn after ``apply`` depends on the vector alone, and two clients given one vector hold the same
numbers bit for bit (reading it back gives it to within rounding: pybullet keeps orientations as matrices). Two
clients built by the same code from the same plan have the same layout (the same body ids, joints and order):
``viewil_sim.human_render`` checks that before a render process draws a recording's frames from the vectors the
simulating process captured.

The vector: per body, its base position (3, metres, world frame) and orientation (4, quaternion x, y, z, w), then
the positions of its non-fixed joints in index order (radians for revolute, metres for prismatic joints).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from view_core.errors import ShapeError

__all__ = ["PoseLayout"]


@dataclass(frozen=True, kw_only=True)
class PoseLayout:
    """bodies: body unique ids in order; joints: per body, the indices of its non-fixed joints."""

    bodies: tuple[int, ...]
    joints: tuple[tuple[int, ...], ...]

    @classmethod
    def of(cls, client: Any) -> PoseLayout:
        """The layout of every body now in ``client``."""
        bodies = tuple(int(client.getBodyUniqueId(i)) for i in range(client.getNumBodies()))
        joints = tuple(
            tuple(j for j in range(client.getNumJoints(b)) if client.getJointInfo(b, j)[2] != client.JOINT_FIXED)
            for b in bodies
        )
        return cls(bodies=bodies, joints=joints)

    @property
    def size(self) -> int:
        """The pose vector's length."""
        return 7 * len(self.bodies) + sum(len(j) for j in self.joints)

    def capture(self, client: Any) -> np.ndarray:
        """(size,) float64: the pose vector of ``client``'s bodies now (module docstring)."""
        out = np.empty(self.size)
        k = 0
        for body, joints in zip(self.bodies, self.joints, strict=True):
            position, orientation = client.getBasePositionAndOrientation(body)
            out[k : k + 3], out[k + 3 : k + 7] = position, orientation
            k += 7
            for j in joints:
                out[k] = client.getJointState(body, j)[0]
                k += 1
        return out

    def apply(self, client: Any, pose: np.ndarray) -> None:
        """Put ``client``'s bodies at ``pose`` ((size,) float64, as ``capture`` returns it)."""
        values = np.asarray(pose, dtype=np.float64)
        if values.shape != (self.size,) or not np.all(np.isfinite(values)):
            raise ShapeError(f"pose vector: expected ({self.size},) finite numbers, got shape {values.shape}")
        k = 0
        for body, joints in zip(self.bodies, self.joints, strict=True):
            client.resetBasePositionAndOrientation(body, values[k : k + 3].tolist(), values[k + 3 : k + 7].tolist())
            k += 7
            for j in joints:
                client.resetJointState(body, j, float(values[k]))
                k += 1

    def to_json(self) -> dict[str, Any]:
        """The layout as JSON (a render process reports its own for the simulating one to compare)."""
        return {"bodies": list(self.bodies), "joints": [list(j) for j in self.joints]}
