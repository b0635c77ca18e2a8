"""The objects on the table in a human demonstration: the manipulated ones and the distractors beside them.

Each object is an ``ObjectSpec`` (name, palette label, shape, size, colour, start pose) that ``scene.json`` records
and ``load`` builds. Distractors are boxes, short cylinders and balls in the ``color`` detector's distractor colours
(``orange``, the nearest to the cup's red, comes first, so any clutter has one), placed by rejection sampling so that

- none lies within ``PATH_CLEARANCE_M`` (plus both objects' radii) of a manipulated object's path over the table
  (start to goal, as a polyline in x, y), nor within ``PAIR_CLEARANCE_M`` of another object;
- none hides a manipulated object from the camera anywhere along its path: where their image boxes overlap, the
  distractor must be the farther of the two.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from view_core.errors import ShapeError
from view_core.model import Camera, SceneObject
from viewil_sim.cup import CupSpec

__all__ = [
    "ObjectSpec",
    "COLOURS",
    "DISTRACTOR_LABELS",
    "CLUTTER_REGION",
    "place_distractors",
    "path_distance",
    "load",
    "object_spec",
]

#: rgba per palette label (viewil_vision's DEFAULT_PALETTE: HSV hue on OpenCV's scale in brackets)
COLOURS: dict[str, tuple[float, float, float, float]] = {
    "cup": (0.85, 0.08, 0.08, 1.0),  # red (0)
    "orange": (0.95, 0.45, 0.05, 1.0),  # hue 13, inside orange's 9-20
    "yellow": (0.92, 0.80, 0.10, 1.0),  # hue 26, inside yellow's 22-35
    "blue": (0.10, 0.25, 0.85, 1.0),  # hue 114, inside blue's 100-130
    "purple": (0.55, 0.12, 0.75, 1.0),  # hue 141, inside purple's 135-160
}
DISTRACTOR_LABELS = ("orange", "yellow", "blue", "purple")
_SHAPES = ("box", "cylinder", "sphere")
#: (x_lo, x_hi, y_lo, y_hi), metres: where distractors may stand (on the table, in the camera's view)
CLUTTER_REGION = (0.30, 0.72, -0.30, 0.30)
PATH_CLEARANCE_M = 0.03
PAIR_CLEARANCE_M = 0.02
_TRIES = 4000
_DISTRACTOR_MASS_KG = 0.2


@dataclass(frozen=True, kw_only=True)
class ObjectSpec:
    """One object. size_m: box (dx, dy, dz); cylinder (radius, height); sphere (radius,). position_m: (3,) its
    centre standing on the table (z = 0 is the table top), yaw_rad about z. label: the palette name it shows as.
    """

    name: str
    label: str
    shape: str
    size_m: tuple[float, ...]
    rgba: tuple[float, float, float, float]
    position_m: tuple[float, float, float]
    yaw_rad: float = 0.0
    role: str = "distractor"

    @property
    def radius_m(self) -> float:
        """The radius of the object's footprint's enclosing circle, metres."""
        if self.shape == "box":
            return math.hypot(self.size_m[0], self.size_m[1]) / 2.0
        return self.size_m[0]

    @property
    def height_m(self) -> float:
        """Its height, metres."""
        return 2.0 * self.size_m[0] if self.shape == "sphere" else self.size_m[-1]

    def corners_m(self, centre_m: np.ndarray | None = None) -> np.ndarray:
        """(8, 3) corners of its axis-aligned bounding box with its centre at ``centre_m`` (default: its start)."""
        c = np.asarray(self.position_m if centre_m is None else centre_m, dtype=np.float64)
        r, h = self.radius_m, self.height_m / 2.0
        offs = np.array([[sx * r, sy * r, sz * h] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return c + offs

    def to_json(self) -> dict[str, Any]:
        """The object as ``scene.json`` lists it."""
        return {
            "name": self.name,
            "label": self.label,
            "role": self.role,
            "shape": self.shape,
            "size_m": list(self.size_m),
            "rgba": list(self.rgba),
            "position_m": list(self.position_m),
            "yaw_rad": self.yaw_rad,
        }


def path_distance(points_xy: np.ndarray, path_xy: np.ndarray) -> np.ndarray:
    """(N,) distance, metres, from each of ``points_xy`` (N, 2) to the polyline ``path_xy`` (K, 2) (K >= 1)."""
    p = np.atleast_2d(np.asarray(points_xy, dtype=np.float64))
    q = np.atleast_2d(np.asarray(path_xy, dtype=np.float64))
    if q.shape[0] == 1:
        return np.asarray(np.linalg.norm(p - q[0], axis=1))
    a, b = q[:-1], q[1:]
    ab = b - a
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    t = np.clip(np.einsum("nij,ij->ni", p[:, None, :] - a[None], ab) / denom, 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    return np.asarray(np.min(np.linalg.norm(p[:, None, :] - nearest, axis=2), axis=1))


def _image_box(camera: Camera, corners_m: np.ndarray) -> tuple[np.ndarray, float]:
    uv = camera.project(corners_m)
    depth = float(np.mean(camera.depth(corners_m)))
    return np.concatenate([np.nanmin(uv, axis=0), np.nanmax(uv, axis=0)]), depth


def _hides(camera: Camera, item: ObjectSpec, target: ObjectSpec, path_m: np.ndarray) -> bool:
    """Whether ``item`` would hide part of ``target`` anywhere along ``path_m`` (K, 3) of target centres."""
    box, depth = _image_box(camera, item.corners_m())
    for centre in path_m:
        tbox, tdepth = _image_box(camera, target.corners_m(centre))
        overlap = box[0] < tbox[2] and tbox[0] < box[2] and box[1] < tbox[3] and tbox[1] < box[3]
        if overlap and depth < tdepth:
            return True
    return False


def _random_distractor(k: int, rng: np.random.Generator) -> tuple[str, str, tuple[float, ...]]:
    label = DISTRACTOR_LABELS[0] if k == 0 else DISTRACTOR_LABELS[int(rng.integers(len(DISTRACTOR_LABELS)))]
    shape = _SHAPES[int(rng.integers(len(_SHAPES)))]
    if shape == "box":
        size: tuple[float, ...] = (rng.uniform(0.04, 0.06), rng.uniform(0.04, 0.06), rng.uniform(0.03, 0.06))
    elif shape == "cylinder":
        size = (rng.uniform(0.02, 0.03), rng.uniform(0.03, 0.06))
    else:
        size = (rng.uniform(0.02, 0.03),)
    return label, shape, tuple(round(float(v), 4) for v in size)


def place_distractors(
    n: int,
    *,
    targets: Sequence[ObjectSpec],
    paths_m: Sequence[np.ndarray],
    camera: Camera,
    rng: np.random.Generator,
    exclude_labels: Sequence[str] = (),
) -> list[ObjectSpec]:
    """``n`` distractors placed as the module docstring says. paths_m[i]: (K, 3) target i's centre along its path."""
    labels = [label for label in DISTRACTOR_LABELS if label not in exclude_labels]
    placed: list[ObjectSpec] = []
    x0, x1, y0, y1 = CLUTTER_REGION
    for k in range(n):
        label, shape, size = _random_distractor(k, rng)
        if label not in labels:
            label = labels[int(rng.integers(len(labels)))]
        for _ in range(_TRIES):
            xy = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
            yaw = float(rng.uniform(-math.pi, math.pi)) if shape == "box" else 0.0
            item = ObjectSpec(
                name=f"{label}_{shape}_{k}",
                label=label,
                shape=shape,
                size_m=size,
                rgba=COLOURS[label],
                position_m=(round(float(xy[0]), 5), round(float(xy[1]), 5), 0.0),
                yaw_rad=yaw,
            )
            item = replace(item, position_m=(*item.position_m[:2], item.height_m / 2.0))
            clear_paths = all(
                path_distance(xy, path[:, :2])[0] >= item.radius_m + target.radius_m + PATH_CLEARANCE_M
                for target, path in zip(targets, paths_m, strict=True)
            )
            clear_others = all(
                math.hypot(xy[0] - o.position_m[0], xy[1] - o.position_m[1])
                >= item.radius_m + o.radius_m + PAIR_CLEARANCE_M
                for o in placed
            )
            if clear_paths and clear_others:
                if not any(_hides(camera, item, t, p) for t, p in zip(targets, paths_m, strict=True)):
                    placed.append(item)
                    break
        else:
            raise ShapeError(f"clutter: no room for distractor {k + 1} of {n} on the table; ask for fewer")
    return placed


def object_spec(obj: SceneObject) -> ObjectSpec:
    """The ``ObjectSpec`` that builds a ``Scene``'s other object (its label is its name: a robot's world draws it,
    no detector is told what it is).
    """
    x, y, z = (float(v) for v in obj.position_m)
    return ObjectSpec(
        name=obj.name,
        label=obj.name,
        shape=obj.shape,
        size_m=obj.size_m,
        rgba=obj.rgba,
        position_m=(x, y, z),
        yaw_rad=obj.yaw_rad,
        role=obj.role,
    )


def load(
    client: Any,
    spec: ObjectSpec,
    folder: Path,
    *,
    cup: CupSpec | None = None,
    shapes: dict[tuple[Any, ...], tuple[int, int]] | None = None,
) -> int:
    """Build ``spec`` in ``client``; a cylinder target uses ``cup``'s calibrated URDF (written into ``folder``).

    ``shapes``: the collision and visual shapes ``client`` already holds, by (shape, size, rgba), filled as they are
    made: pybullet keeps a created shape until the client closes, so a world re-built at every reset reuses them.
    """
    pos = [float(v) for v in spec.position_m]
    orn = client.getQuaternionFromEuler([0.0, 0.0, float(spec.yaw_rad)])
    if spec.role == "target":
        assert cup is not None, "a target needs the cup's spec"
        urdf = Path(folder) / f"{spec.name}.urdf"
        tinted = CupSpec(
            radius_m=cup.radius_m, height_m=cup.height_m, mass_kg=cup.mass_kg, friction=cup.friction, rgba=spec.rgba
        )
        urdf.write_text(tinted.urdf(), encoding="utf-8")
        pos[2] += 0.001  # the convex hull's margin: see stage._SPAWN_CLEARANCE_M
        return int(client.loadURDF(str(urdf), pos, orn))
    key = (spec.shape, tuple(spec.size_m), tuple(spec.rgba))
    if shapes is not None and key in shapes:
        col, vis = shapes[key]
    else:
        col, vis = _shapes(client, spec)
        if shapes is not None:
            shapes[key] = (col, vis)
    return int(
        client.createMultiBody(
            baseMass=_DISTRACTOR_MASS_KG,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=pos,
            baseOrientation=orn,
        )
    )


def _shapes(client: Any, spec: ObjectSpec) -> tuple[int, int]:
    if spec.shape == "box":
        half = [v / 2.0 for v in spec.size_m]
        col = client.createCollisionShape(client.GEOM_BOX, halfExtents=half)
        vis = client.createVisualShape(client.GEOM_BOX, halfExtents=half, rgbaColor=spec.rgba)
    elif spec.shape == "cylinder":
        r, h = spec.size_m
        col = client.createCollisionShape(client.GEOM_CYLINDER, radius=r, height=h)
        vis = client.createVisualShape(client.GEOM_CYLINDER, radius=r, length=h, rgbaColor=spec.rgba)
    else:
        (r,) = spec.size_m
        col = client.createCollisionShape(client.GEOM_SPHERE, radius=r)
        vis = client.createVisualShape(client.GEOM_SPHERE, radius=r, rgbaColor=spec.rgba)
    return int(col), int(vis)
