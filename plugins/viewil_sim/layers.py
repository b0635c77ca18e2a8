"""The robot camera's view in two layers: the still scene drawn once, the moving bodies every view
(docs/decisions.md#sim.camera_layers).

What is left of a tiny-renderer view once the arm and the floor are cheap is shading the pixels that are seen, and
most of them are the table and the floor, which never move. ``LayeredCamera`` renders those once (colour and depth
buffer), keeps visual copies of the moving bodies (the arm, the cup and the scene's other objects, which the arm
can push) in a pybullet client of their own, and for
each view copies their joint positions and pose there, renders them alone and lays them over the still layer where
they are nearer (or as near: the moving bodies are loaded after the still ones, and the renderer lets a later
fragment of equal depth win). The tiny renderer shades each fragment from its own triangle only (no shadows,
no reflections), so the composite is the image a single pass over every body draws.

The moving bodies are drawn only in the window of pixels they can cover: their links' bounding boxes, grown by
``MARGIN_M`` (the boxes bound the collision shapes; the visuals lie within them) and projected, through a projection
matrix that maps that window onto a small image of its own (the same pixel centres; depth buffers agree to float
rounding, ~1e-7) — unless the scene has other objects than the cup: then over the whole image. The renderer draws
a client's first image slightly differently (a pixel or so); each client draws one image it throws away before the
first that counts.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from viewil_sim.camera import CameraRig, depth_from_zbuffer
from viewil_sim.clutter import ObjectSpec, load
from viewil_sim.cup import CupSpec

__all__ = ["LayeredCamera", "MARGIN_M"]

#: how far a moving body's visual may lie outside its links' (collision) bounding boxes, metres
MARGIN_M = 0.03
#: pixels added around the projected window (rasterisation reaches a pixel whose centre a triangle covers)
_PAD_PX = 2


class LayeredCamera:
    """Renders ``rig``'s view of ``client``'s scene as the still layer plus the moving bodies (module docstring).

    Construct it after the still bodies are loaded and before any moving one, then ``add_arm``, ``track_cup`` and
    ``track_others``.
    """

    def __init__(self, client: Any, rig: CameraRig, *, data_path: str) -> None:
        import pybullet
        from pybullet_utils.bullet_client import BulletClient

        self.rig = rig
        self._client = client
        self._draw(client)  # thrown away: the first image a client draws differs by a pixel or so (module docstring)
        rgb, z = self._draw(client)
        cam = rig.camera
        self._camera_from_world = np.linalg.inv(cam.world_from_camera)
        self._still = (rgb, z, depth_from_zbuffer(z, cam.height_px, cam.width_px))
        movers = BulletClient(connection_mode=pybullet.DIRECT)
        movers.setAdditionalSearchPath(data_path)
        self._movers = movers
        self._arm: tuple[int, int, list[int]] | None = None  # (body in client, copy, movable joints)
        self._cup_urdf: str | None = None
        self._cup: tuple[int, int] | None = None  # (body in client, copy)
        self._others: list[tuple[int, int]] = []  # (body in client, copy) per other object, in load order
        self._shapes: dict[tuple[Any, ...], tuple[int, int]] = {}  # their shapes in the movers' client

    def _draw(self, client: Any, window: tuple[int, int, int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (h, w, 3) uint8, depth buffer (h, w) float32) of ``window`` (u0, v0, w, h) pixels, or the image."""
        cam = self.rig.camera
        W, H = cam.width_px, cam.height_px
        view, proj = self.rig.matrices(client)
        u0, v0, w, h = window if window is not None else (0, 0, W, H)
        if (w, h) != (W, H):
            # normalised device x in [-1, 1] spans W pixels; the window's must span w, from pixel u0 (y: rows down)
            s = np.eye(4)
            s[0, 0], s[0, 3] = W / w, (W - 2 * u0 - w) / w
            s[1, 1], s[1, 3] = H / h, -(H - 2 * v0 - h) / h
            proj = (s @ np.asarray(proj, dtype=np.float64).reshape(4, 4).T).T.reshape(-1).tolist()
        _, _, rgba, zbuf, _ = client.getCameraImage(
            w,
            h,
            viewMatrix=view,
            projectionMatrix=proj,
            renderer=client.ER_TINY_RENDERER,
            flags=client.ER_NO_SEGMENTATION_MASK,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3]
        z = np.asarray(zbuf, dtype=np.float32).reshape(h, w)
        return rgb, z

    def _window(self) -> tuple[int, int, int, int] | None:
        """(u0, v0, w, h) the pixels the moving bodies can cover; None for the whole image (or nothing to draw)."""
        if self._others:
            # a window cuts the projection's float rounding differently, enough to flip an edge pixel between two
            # faces; with the other objects spread over the table it saved nothing (docs/decisions.md#sim.scene_others)
            return None
        m = self._movers
        boxes = []
        if self._arm is not None:
            copy = self._arm[1]
            boxes += [m.getAABB(copy, link) for link in range(-1, m.getNumJoints(copy))]
        if self._cup is not None:
            boxes.append(m.getAABB(self._cup[1]))
        if not boxes:
            return None
        lo = np.array([b[0] for b in boxes]) - MARGIN_M
        hi = np.array([b[1] for b in boxes]) + MARGIN_M
        corners = np.stack([np.where(np.array([i & 1, i & 2, i & 4]) > 0, hi, lo) for i in range(8)], axis=1)
        pts = corners.reshape(-1, 3) @ self._camera_from_world[:3, :3].T + self._camera_from_world[:3, 3]
        if np.any(pts[:, 2] <= 0):
            return None  # a box reaches behind the camera: draw the whole image
        cam = self.rig.camera
        u = cam.fx_px * pts[:, 0] / pts[:, 2] + cam.cx_px
        v = cam.fy_px * pts[:, 1] / pts[:, 2] + cam.cy_px
        u0 = max(0, int(np.floor(u.min())) - _PAD_PX)
        v0 = max(0, int(np.floor(v.min())) - _PAD_PX)
        u1 = min(cam.width_px, int(np.ceil(u.max())) + _PAD_PX + 1)
        v1 = min(cam.height_px, int(np.ceil(v.max())) + _PAD_PX + 1)
        if u1 <= u0 or v1 <= v0:
            return (0, 0, 1, 1)  # out of view: a one-pixel window the still layer wins
        return (u0, v0, u1 - u0, v1 - v0)

    def add_arm(self, urdf: str, body: int) -> None:
        """A visual copy of the fixed-base robot ``body`` (loaded in the scene's client from ``urdf``)."""
        copy = self._movers.loadURDF(urdf, [0.0, 0.0, 0.0], useFixedBase=True)
        self._draw(self._movers)  # thrown away (module docstring)
        joints = [
            j
            for j in range(self._client.getNumJoints(body))
            if self._client.getJointInfo(body, j)[2] != self._client.JOINT_FIXED
        ]
        self._arm = (body, copy, joints)

    def track_cup(self, urdf: str, body: int) -> None:
        """Follow the scene's cup ``body`` (re-loaded at every reset) with one copy loaded from ``urdf`` once."""
        if self._cup is None or urdf != self._cup_urdf:
            if self._cup is not None:
                self._movers.removeBody(self._cup[1])
            self._cup = (body, self._movers.loadURDF(urdf))
            self._cup_urdf = urdf
        else:
            self._cup = (body, self._cup[1])

    def track_others(self, specs: Sequence[ObjectSpec], bodies: Sequence[int], folder: Path, *, cup: CupSpec) -> None:
        """Follow the scene's other objects ``bodies`` (built from ``specs`` at a reset): the arm can push them, so
        they are movers. The last reset's copies are removed, newest first, and fresh ones built after the cup's.
        """
        for _, copy in reversed(self._others):
            self._movers.removeBody(copy)
        self._others = [
            (body, load(self._movers, spec, folder, cup=cup, shapes=self._shapes))
            for spec, body in zip(specs, bodies, strict=True)
        ]

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """(rgb, depth): (H, W, 3) uint8 and (H, W) float32 metres along the optical axis, as ``CameraRig.render``."""
        c, m = self._client, self._movers
        if self._arm is not None:
            body, copy, joints = self._arm
            for j, state in zip(joints, c.getJointStates(body, joints), strict=True):
                m.resetJointState(copy, j, state[0])
        if self._cup is not None:
            body, copy = self._cup
            pos, orn = c.getBasePositionAndOrientation(body)
            m.resetBasePositionAndOrientation(copy, pos, orn)
        for body, copy in self._others:
            pos, orn = c.getBasePositionAndOrientation(body)
            m.resetBasePositionAndOrientation(copy, pos, orn)
        window = self._window()
        rgb_m, z_m = self._draw(m, window)
        rgb_s, z_s, depth_s = self._still
        u0, v0, w, h = window if window is not None else (0, 0, z_s.shape[1], z_s.shape[0])
        rgb, depth = rgb_s.copy(), depth_s.copy()
        near = z_m <= z_s[v0 : v0 + h, u0 : u0 + w]
        rgb[v0 : v0 + h, u0 : u0 + w][near] = rgb_m[near]
        z_near = z_m[near]
        # elementwise, as converting the whole buffer would
        depth[v0 : v0 + h, u0 : u0 + w][near] = depth_from_zbuffer(z_near, 1, z_near.size)[0]
        return rgb, depth

    def close(self) -> None:
        """Disconnect the moving bodies' client. Safe to call twice."""
        if self._movers is not None:
            self._movers.disconnect()
            self._movers = None
