"""The floor's visual, cut to the tiles the robot camera can see (docs/decisions.md#sim.floor_tiles).

pybullet_data's ``plane.urdf`` draws two 200 m triangles. The tiny renderer tests every pixel of a triangle's screen
bounding box, so those two cost ~20 ms of a 320 x 240 view, although the table top hides most of the floor from the
robot camera. ``write_floor`` writes a copy of ``plane.urdf`` whose visual is a grid of ``tile_m`` squares with the
same texture coordinates (one checker repeat per 2 m), keeping only the tiles that can reach a pixel:

- a tile wholly outside the camera's view frustum (all corners beyond one of its planes, near and far included) is
  dropped;
- a tile the table top hides is dropped: with the eye above the table top, a floor point is hidden when the segment
  from the eye to it crosses the table-top rectangle; a central projection maps the tile onto the table's plane as a
  convex quadrilateral, so when its four corners cross inside the (convex) rectangle, all of it does.

The collision box and every other line of the URDF are pybullet_data's, so the physics is the same.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from view_core.model import Camera

__all__ = ["write_floor", "visible_tiles"]

_PLANE_URDF = "plane.urdf"
_PLANE_MESH = "plane100.obj"
_PLANE_MTL = "plane.mtl"
#: plane100.obj spans x, y in [-100, 100] m with texture coordinate (x + 100, y + 100) / 2
_HALF_M = 100.0


def visible_tiles(
    camera: Camera,
    *,
    floor_z_m: float,
    table_top_m: tuple[float, float, float, float, float],
    tile_m: float,
    near_m: float,
    far_m: float,
) -> np.ndarray:
    """(K, 2) the lower corners (x, y), metres, of the floor tiles at height ``floor_z_m`` the camera may see.

    table_top_m: (x0, x1, y0, y1, z) the table top's rectangle and height, base frame.
    """
    eye = camera.world_from_camera[:3, 3]
    camera_from_world = np.linalg.inv(camera.world_from_camera)
    reach = far_m / _cos_half_diagonal(camera)  # no visible point lies farther from the eye
    lo = np.maximum(np.floor((eye[:2] - reach + _HALF_M) / tile_m) * tile_m - _HALF_M, -_HALF_M)
    hi = np.minimum(eye[:2] + reach, _HALF_M)
    xs = np.arange(lo[0], hi[0], tile_m)
    ys = np.arange(lo[1], hi[1], tile_m)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    tiles = np.stack([gx.ravel(), gy.ravel()], axis=1)
    offsets = np.array([[0.0, 0.0], [tile_m, 0.0], [tile_m, tile_m], [0.0, tile_m]])
    corners = np.minimum(tiles[:, None, :] + offsets[None], _HALF_M)  # (T, 4, 2)
    world = np.concatenate([corners, np.full((*corners.shape[:2], 1), floor_z_m)], axis=2)
    cam = world @ camera_from_world[:3, :3].T + camera_from_world[:3, 3]  # (T, 4, 3), OpenCV axes
    x, y, z = cam[..., 0], cam[..., 1], cam[..., 2]
    tan_x = (camera.width_px / 2.0) / camera.fx_px
    tan_y = (camera.height_px / 2.0) / camera.fy_px
    outside = (
        np.all(z < near_m, axis=1)
        | np.all(z > far_m, axis=1)
        | np.all(x > tan_x * z, axis=1)
        | np.all(x < -tan_x * z, axis=1)
        | np.all(y > tan_y * z, axis=1)
        | np.all(y < -tan_y * z, axis=1)
    )
    x0, x1, y0, y1, top_z = table_top_m
    hidden = np.zeros(len(tiles), dtype=bool)
    if eye[2] > top_z > floor_z_m:
        t = (eye[2] - top_z) / (eye[2] - floor_z_m)  # where the eye-to-floor segment crosses the table's plane
        cross = eye[:2] + (corners - eye[:2]) * t
        inside = (cross[..., 0] > x0) & (cross[..., 0] < x1) & (cross[..., 1] > y0) & (cross[..., 1] < y1)
        hidden = np.all(inside, axis=1)
    return tiles[~outside & ~hidden]


def _cos_half_diagonal(camera: Camera) -> float:
    """The cosine of the angle between the optical axis and an image corner's ray."""
    tx = (camera.width_px / 2.0) / camera.fx_px
    ty = (camera.height_px / 2.0) / camera.fy_px
    return 1.0 / math.sqrt(1.0 + tx * tx + ty * ty)


def write_floor(data_path: str | Path, folder: str | Path, tiles_xy_m: np.ndarray, tile_m: float) -> Path:
    """Write ``folder/floor/plane.urdf``: pybullet_data's plane with its visual mesh made of ``tiles_xy_m`` (K, 2)
    (lower corners, metres, in the plane's frame) and the plane's material and texture. Returns the URDF path.
    """
    src = Path(data_path)
    out = Path(folder) / "floor"
    out.mkdir(parents=True, exist_ok=True)
    tiles = np.asarray(tiles_xy_m, dtype=np.float64).reshape(-1, 2)
    offsets = np.array([[0.0, 0.0], [tile_m, 0.0], [tile_m, tile_m], [0.0, tile_m]])
    corners = np.minimum(tiles[:, None, :] + offsets[None], _HALF_M).reshape(-1, 2)
    mtl = (src / _PLANE_MTL).read_text()
    lines = [f"mtllib {_PLANE_MTL}", "o Floor"]
    lines += [f"v {x:.6f} {y:.6f} 0.000000" for x, y in corners]
    lines += [f"vt {(x + _HALF_M) / 2:.6f} {(y + _HALF_M) / 2:.6f}" for x, y in corners]
    lines += ["usemtl Material", "s off"]
    for k in range(len(tiles)):  # plane100.obj's winding: counter-clockwise seen from above
        a, b, c, d = (4 * k + i + 1 for i in range(4))
        lines += [f"f {a}/{a} {b}/{b} {c}/{c}", f"f {a}/{a} {c}/{c} {d}/{d}"]
    (out / "floor.obj").write_text("\n".join(lines) + "\n")
    (out / _PLANE_MTL).write_text(mtl)
    for texture in re.findall(r"^\s*map_\w+\s+(\S+)", mtl, flags=re.M):
        if (src / texture).is_file():
            (out / texture).write_bytes((src / texture).read_bytes())
    urdf = (src / _PLANE_URDF).read_text()
    if f'"{_PLANE_MESH}"' not in urdf:
        raise ValueError(f"write_floor: {src / _PLANE_URDF} does not draw {_PLANE_MESH}")
    path = out / _PLANE_URDF
    path.write_text(urdf.replace(f'"{_PLANE_MESH}"', '"floor.obj"'))
    return path
