"""The simulated demonstrator's hand: a green-gloved, articulated hand on a grey sleeve, shaped nothing like a Panda.

One pybullet multibody with no collision shapes and no mass: it is posed kinematically (it teleports to where the
script says at every frame) and never pushes anything; a held object follows it through a fixed constraint
(``viewil_sim.human``). Shapes, in the hand's frame (x: along the fingers, y: across the palm, z: the back of the
hand; the palm faces -z):

- the palm: a 9 x 8.4 x 2.4 cm box, its centre the hand's origin, the ``wrist_m`` that ``truth.json`` records; on
  its inside (the face towards -z) a cyan patch (``PALM_RGBA``, 8 x 7.4 cm, 1 mm thick) of a colour of its own, so
  that a detector can find the palm apart from the fingers (``marker``'s ``wrist_rule = "palm"``): the palm's
  centre is the patch's, ``PALM_DEPTH_M`` behind its visible surface;
- four fingers on the palm's front edge, each two capsules (proximal and distal, 1.7 cm thick) on revolute joints
  about y, and a thumb of two capsules under the palm's back half: at ``curl = 0`` they are open (splayed), at
  ``curl = 1`` they wrap an object in front of the palm;
- a forearm in a grey sleeve, from the palm's back edge towards the demonstrator.

In the world (``HAND_ROTATION``) the hand grasps from the side, from behind the object as seen by the camera: palm
vertical and facing +x (towards the camera), fingers along +y wrapping the object's +y side, the thumb its -y side,
their tips reaching round to its front, where they hide a little of it; the forearm rises behind, to the -y side.
The glove's colour is a saturated green (OpenCV hue ~64, inside the ``marker`` detector's default 40-85), its palm
patch a saturated cyan (hue ~94, inside ``marker``'s default palm range 87-98, a hue no palette colour uses); the
sleeve is a light, unsaturated grey that no palette colour matches.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "GloveHand",
    "GLOVE_RGBA",
    "PALM_RGBA",
    "PALM_DEPTH_M",
    "SLEEVE_RGBA",
    "PALM_HALF_M",
    "FINGER_RADIUS_M",
    "HAND_ROTATION",
    "HAND_ORIENTATION",
]

GLOVE_RGBA = (0.12, 0.72, 0.22, 1.0)
SLEEVE_RGBA = (0.78, 0.78, 0.80, 1.0)
PALM_RGBA = (0.05, 0.70, 0.80, 1.0)
#: the palm's half extents, metres
PALM_HALF_M = (0.045, 0.042, 0.012)
#: the palm patch's half extents (on the palm's -z face, centred), metres
_PATCH_HALF_M = (0.040, 0.037, 0.0005)
#: the palm's centre lies this far behind the patch's visible surface: half the palm's thickness plus the patch's
PALM_DEPTH_M = PALM_HALF_M[2] + 2 * _PATCH_HALF_M[2]
FINGER_RADIUS_M = 0.0085
THUMB_RADIUS_M = 0.0095
#: (y offset on the palm's front edge, proximal length, distal length), metres: index to little finger
_FINGERS = ((-0.030, 0.034, 0.024), (-0.010, 0.036, 0.026), (0.010, 0.034, 0.024), (0.030, 0.028, 0.020))
#: the thumb's root under the palm (x, y, z) and its two lengths, metres
_THUMB_ROOT_M = (-0.026, -0.012, -0.010)
_THUMB_LENGTHS_M = (0.030, 0.026)
#: joint angles (proximal, distal), radians, open and closed; positive curls the fingers down (towards -z)
_FINGER_OPEN = (math.radians(25.0), math.radians(15.0))
_FINGER_CLOSED = (math.radians(78.0), math.radians(22.0))
#: the thumb hangs from the palm; positive swings its tip back (-x), i.e. open
_THUMB_OPEN = (math.radians(50.0), math.radians(10.0))
_THUMB_CLOSED = (math.radians(8.0), math.radians(-8.0))
_SLEEVE_RADIUS_M = 0.032
_SLEEVE_LENGTH_M = 0.26
#: the hand in the world (a side grasp from behind, palm towards +x, fingers along +y): world_from_hand rotation,
#: columns the hand's x (fingers: world +y), y (across the palm: world -z) and z (back of the hand: world -x)
HAND_ROTATION = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
#: the forearm leaves the wrist towards the demonstrator (behind the hand, to its right, and up), world frame
_SLEEVE_DIRECTION = np.array([-0.75, -0.35, 0.55]) / np.linalg.norm([-0.75, -0.35, 0.55])


def _quat_y(angle: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``angle`` about y."""
    return (0.0, math.sin(angle / 2.0), 0.0, math.cos(angle / 2.0))


def _quat_z_to(d: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of the shortest rotation taking +z onto the unit vector ``d``."""
    axis = np.cross([0.0, 0.0, 1.0], d)
    s = float(np.linalg.norm(axis))
    angle = math.atan2(s, float(d[2]))
    if s < 1e-12:
        return (0.0, 0.0, 0.0, 1.0) if d[2] > 0 else (1.0, 0.0, 0.0, 0.0)
    a = axis / s * math.sin(angle / 2.0)
    return (float(a[0]), float(a[1]), float(a[2]), math.cos(angle / 2.0))


def _quat_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of the rotation matrix ``R`` (3, 3)."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2.0
    x = math.copysign(math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2.0, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2.0, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2.0, R[1, 0] - R[0, 1])
    return (x, y, z, w)


HAND_ORIENTATION = _quat_from_matrix(HAND_ROTATION)


class GloveHand:
    """The hand in one client. ``pose(wrist_m, curl)`` puts it there; ``joint_targets`` says how its joints bend."""

    def __init__(self, client: Any) -> None:
        c = self.client = client
        palm = c.createVisualShape(c.GEOM_BOX, halfExtents=PALM_HALF_M, rgbaColor=GLOVE_RGBA)
        # a capsule lies along its local z; rotating z onto +x (about y by +90 deg) makes it point along the finger
        along_x = _quat_y(math.pi / 2.0)
        down = (0.0, 0.0, 0.0, 1.0)  # the thumb hangs along -z: its capsule's z axis as it is, offset downwards
        shapes: list[int] = []
        positions: list[tuple[float, float, float]] = []
        parents: list[int] = []
        kinds: list[int] = []

        def capsule(radius: float, length: float, rgba: Any, offset: Any, orn: Any) -> int:
            return int(
                c.createVisualShape(
                    c.GEOM_CAPSULE,
                    radius=radius,
                    length=length,
                    rgbaColor=rgba,
                    visualFramePosition=offset,
                    visualFrameOrientation=orn,
                )
            )

        def add(shape: int, at: tuple[float, float, float], parent: int, kind: int) -> int:
            shapes.append(shape)
            positions.append(at)
            parents.append(parent)
            kinds.append(kind)
            return len(shapes)  # link indices are 0-based; a child's parent index is the parent's index + 1

        half = _SLEEVE_LENGTH_M / 2.0 + _SLEEVE_RADIUS_M * 0.5
        arm = HAND_ROTATION.T @ _SLEEVE_DIRECTION  # in the hand's frame
        sleeve = capsule(_SLEEVE_RADIUS_M, _SLEEVE_LENGTH_M, SLEEVE_RGBA, tuple(half * arm), _quat_z_to(arm))
        add(sleeve, (-PALM_HALF_M[0], 0.0, 0.0), 0, c.JOINT_FIXED)
        self._fingers: list[int] = []
        for y, prox, dist in _FINGERS:
            p = capsule(FINGER_RADIUS_M, prox, GLOVE_RGBA, (prox / 2.0, 0.0, 0.0), along_x)
            d = capsule(FINGER_RADIUS_M, dist, GLOVE_RGBA, (dist / 2.0, 0.0, 0.0), along_x)
            k = add(p, (PALM_HALF_M[0] - 0.002, y, -0.004), 0, c.JOINT_REVOLUTE)
            add(d, (prox, 0.0, 0.0), k, c.JOINT_REVOLUTE)
            self._fingers += [k - 1, k]
        t0, t1 = _THUMB_LENGTHS_M
        tp = capsule(THUMB_RADIUS_M, t0, GLOVE_RGBA, (0.0, 0.0, -t0 / 2.0), down)
        td = capsule(THUMB_RADIUS_M, t1, GLOVE_RGBA, (0.0, 0.0, -t1 / 2.0), down)
        k = add(tp, _THUMB_ROOT_M, 0, c.JOINT_REVOLUTE)
        add(td, (0.0, 0.0, -t0), k, c.JOINT_REVOLUTE)
        self._thumb = [k - 1, k]
        patch = c.createVisualShape(c.GEOM_BOX, halfExtents=_PATCH_HALF_M, rgbaColor=PALM_RGBA)
        add(patch, (0.0, 0.0, -PALM_HALF_M[2] - _PATCH_HALF_M[2]), 0, c.JOINT_FIXED)
        n = len(shapes)
        self.body = int(
            c.createMultiBody(
                baseMass=0.0,
                baseCollisionShapeIndex=-1,
                baseVisualShapeIndex=palm,
                basePosition=(0.0, 0.0, 1.0),
                linkMasses=[0.0] * n,
                linkCollisionShapeIndices=[-1] * n,
                linkVisualShapeIndices=shapes,
                linkPositions=positions,
                linkOrientations=[(0.0, 0.0, 0.0, 1.0)] * n,
                linkInertialFramePositions=[(0.0, 0.0, 0.0)] * n,
                linkInertialFrameOrientations=[(0.0, 0.0, 0.0, 1.0)] * n,
                linkParentIndices=parents,
                linkJointTypes=kinds,
                linkJointAxis=[(0.0, 1.0, 0.0)] * n,
            )
        )

    @staticmethod
    def joint_targets(curl: float) -> dict[str, tuple[float, float]]:
        """The (proximal, distal) angles, radians, of a finger and of the thumb at ``curl`` in [0, 1]."""
        s = min(max(float(curl), 0.0), 1.0)

        def mix(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
            return (a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]))

        return {"finger": mix(_FINGER_OPEN, _FINGER_CLOSED), "thumb": mix(_THUMB_OPEN, _THUMB_CLOSED)}

    def pose(self, wrist_m: np.ndarray, curl: float) -> None:
        """Put the palm's centre at ``wrist_m`` (3,) (palm towards +x, fingers along +y), bent by ``curl`` (0 to 1)."""
        c = self.client
        c.resetBasePositionAndOrientation(self.body, [float(v) for v in wrist_m], HAND_ORIENTATION)
        angles = self.joint_targets(curl)
        for i, j in enumerate(self._fingers):
            c.resetJointState(self.body, j, angles["finger"][i % 2])
        for i, j in enumerate(self._thumb):
            c.resetJointState(self.body, j, angles["thumb"][i % 2])
