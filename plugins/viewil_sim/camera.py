"""The fixed RGB-D camera: a ``view_core.model.Camera`` and the matching pybullet view/projection for rendering.

One pinhole model serves both: ``Camera.project`` (pure numpy) gives the pixels the reward compares, and
``CameraRig.render`` draws frames whose pixels agree with it (fx = fy = (H / 2) / tan(fov / 2), principal point at
the image centre; pybullet's OpenGL camera looks along -z with y up, OpenCV's along +z with y down).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from view_core.model import Camera

__all__ = ["CameraRig", "look_at", "depth_from_zbuffer", "NEAR_M", "FAR_M"]

NEAR_M = 0.05
FAR_M = 5.0


def look_at(eye_m: np.ndarray, target_m: np.ndarray, up: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) world_from_camera for a camera at ``eye_m`` looking at ``target_m``, OpenCV axes (x right, y down)."""
    eye = np.asarray(eye_m, dtype=np.float64)
    forward = np.asarray(target_m, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=np.float64))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, down, forward, eye
    return T


class CameraRig:
    """A camera fixed in the base frame. width_px, height_px: image size; fov_deg: vertical field of view."""

    def __init__(
        self, *, width_px: int, height_px: int, fov_deg: float, eye_m: tuple[float, ...], target_m: tuple[float, ...]
    ) -> None:
        f = (height_px / 2.0) / math.tan(math.radians(fov_deg) / 2.0)
        self.camera = Camera(
            width_px=width_px,
            height_px=height_px,
            fx_px=f,
            fy_px=f,
            cx_px=width_px / 2.0,
            cy_px=height_px / 2.0,
            world_from_camera=look_at(np.asarray(eye_m), np.asarray(target_m)),
        )
        self._eye = [float(v) for v in eye_m]
        self._target = [float(v) for v in target_m]
        self._fov = float(fov_deg)
        self._view: Any = None
        self._proj: Any = None

    def matrices(self, client: Any) -> tuple[Any, Any]:
        """The (view, projection) matrices pybullet renders for this camera (computed once, then cached)."""
        if self._view is None:
            cam = self.camera
            self._view = client.computeViewMatrix(self._eye, self._target, [0.0, 0.0, 1.0])
            self._proj = client.computeProjectionMatrixFOV(self._fov, cam.width_px / cam.height_px, NEAR_M, FAR_M)
        return self._view, self._proj

    def render(self, client: Any) -> tuple[np.ndarray, np.ndarray]:
        """(rgb, depth): (H, W, 3) uint8 and (H, W) float32 metres along the optical axis.

        Drawn by pybullet's TINY renderer, on the CPU, so no GPU is needed (docs/decisions.md#sim.renderer).
        """
        cam = self.camera
        view, proj = self.matrices(client)
        _, _, rgba, zbuf, _ = client.getCameraImage(
            cam.width_px,
            cam.height_px,
            viewMatrix=view,
            projectionMatrix=proj,
            renderer=client.ER_TINY_RENDERER,
            flags=client.ER_NO_SEGMENTATION_MASK,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(cam.height_px, cam.width_px, 4)[:, :, :3].copy()
        return rgb, depth_from_zbuffer(zbuf, cam.height_px, cam.width_px)


def depth_from_zbuffer(zbuf: Any, height_px: int, width_px: int) -> np.ndarray:
    """(H, W) float32 metres along the optical axis from pybullet's OpenGL depth buffer (values in [0, 1])."""
    z = np.asarray(zbuf, dtype=np.float64).reshape(height_px, width_px)
    depth = FAR_M * NEAR_M / (FAR_M - (FAR_M - NEAR_M) * z)
    return depth.astype(np.float32)
