"""view_core.camera_observer: a held object whose top the hand hides, seen by an oblique camera (ray-cast cylinder),
and the metres-per-pixel scale the observer records for a pixel reward's done test."""

from __future__ import annotations

import numpy as np
import pytest

from view_core.camera_observer import CameraObserver, CameraObserverConfig
from view_core.interfaces import ObjectDetection, ObjectDetector
from view_core.model import Camera, RolloutResult

W, H, F_PX = 320, 240, 300.0
EYE_M = np.array([1.0, 0.0, 0.7])
CUP_R_M, CUP_H_M = 0.04, 0.10
CUP_XY_M = np.array([0.5, 0.0])
RED = (200, 30, 30)


def oblique_camera() -> Camera:
    """A camera at ``EYE_M`` looking down at the table near the cup, OpenCV axes (x right, y down, z forward)."""
    forward = np.array([0.5, 0.0, 0.05]) - EYE_M
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    T = np.eye(4)
    T[:3, :3] = np.stack([right, down, forward], axis=1)
    T[:3, 3] = EYE_M
    return Camera(width_px=W, height_px=H, fx_px=F_PX, fy_px=F_PX, cx_px=W / 2, cy_px=H / 2, world_from_camera=T)


def render(cam: Camera, base_z_m: float, *, hide_above_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """RGB (H, W, 3) and depth (H, W) of an upright red cylinder (radius ``CUP_R_M``, height ``CUP_H_M``) whose base
    is at ``base_z_m`` over a grey table at z = 0; with ``hide_above_m``, a palm 2 cm in front of the cup covers every
    cup pixel higher than that above its base (what a closed hand does to the top of what it holds).
    """
    v, u = np.mgrid[0:H, 0:W] + 0.5
    rays = np.stack([(u - cam.cx_px) / F_PX, (v - cam.cy_px) / F_PX, np.ones_like(u)], axis=-1)
    d = rays @ cam.world_from_camera[:3, :3].T  # per unit of optical depth, so a hit's t is its depth
    o = EYE_M
    top = base_z_m + CUP_H_M
    t_table = -o[2] / d[..., 2]
    t = np.full((H, W), np.inf)
    # the side: |(o + t d - c)_xy| = r, nearest root, inside the cup's height
    dxy, oxy = d[..., :2], o[:2] - CUP_XY_M
    a = np.sum(dxy**2, axis=-1)
    b = 2 * np.sum(dxy * oxy, axis=-1)
    c = float(np.sum(oxy**2)) - CUP_R_M**2
    disc = b**2 - 4 * a * c
    with np.errstate(invalid="ignore"):
        t_side = (-b - np.sqrt(disc)) / (2 * a)
    z_side = o[2] + t_side * d[..., 2]
    side = (disc >= 0) & (z_side >= base_z_m) & (z_side <= top)
    t[side] = t_side[side]
    t_cap = (top - o[2]) / d[..., 2]
    cap_xy = o[:2] + t_cap[..., None] * dxy
    cap = np.sum((cap_xy - CUP_XY_M) ** 2, axis=-1) <= CUP_R_M**2
    t = np.where(cap & (t_cap < t), t_cap, t)
    cup = np.isfinite(t)
    rgb = np.full((H, W, 3), 128, dtype=np.uint8)
    rgb[cup] = RED
    depth = np.where(cup, t, t_table).astype(np.float32)
    if hide_above_m is not None:
        z_hit = o[2] + t * d[..., 2]
        palm = cup & (z_hit > base_z_m + hide_above_m)
        rgb[palm] = (90, 90, 160)
        depth[palm] = t[palm] - 0.02
    return rgb, depth


class Red(ObjectDetector):
    """Every red pixel is the cup: one detection with its mask, centroid and box."""

    def detect(self, rgb: np.ndarray) -> list[ObjectDetection]:
        mask = (rgb[..., 0] > 150) & (rgb[..., 1] < 80)
        if not mask.any():
            return []
        rows, cols = np.nonzero(mask)
        box = np.array([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1], dtype=np.float64)
        return [
            ObjectDetection(tag="cup", box_px=box, score=1.0, mask=mask, centroid_px=np.array([cols, rows]).mean(1))
        ]


def lift_rollout(cam: Camera) -> tuple[RolloutResult, np.ndarray]:
    """Row 0: the cup at rest; row 1: held 10 cm up, the palm hiding all but its bottom third. Returns the rollout
    and the cup's true centres (2, 3)."""
    lift_m = 0.10
    rest = render(cam, 0.0)
    held = render(cam, lift_m, hide_above_m=CUP_H_M / 3)
    centres = np.array([[*CUP_XY_M, CUP_H_M / 2], [*CUP_XY_M, lift_m + CUP_H_M / 2]])
    ee = np.array([[0.45, 0.0, 0.35], centres[1] + [0.0, 0.0, 0.03]])
    rollout = RolloutResult(
        ee_positions_m=ee,
        object_positions_m=centres,
        holding=np.array([False, True]),
        object_start_m=centres[0],
        object_final_m=centres[1],
        object_upright=True,
        waypoint_rgb=np.stack([rest[0], held[0]]),
        waypoint_depth_m=np.stack([rest[1], held[1]]),
    )
    return rollout, centres


def test_a_held_cup_whose_top_the_palm_hides_reads_at_its_centre_not_at_its_visible_part():
    cam = oblique_camera()
    rollout, centres = lift_rollout(cam)
    gripper = np.array([0.0, 1.0])
    seen = CameraObserver(Red(), cam, "cup").observe(rollout, gripper).rollout
    visible = CameraObserver(Red(), cam, "cup", CameraObserverConfig(held_height="visible")).observe(rollout, gripper)
    old = visible.rollout
    # the rest row reads the cup's centre within 1 cm either way: the rule only acts under a closed hand
    np.testing.assert_array_equal(seen.object_positions_m[0], old.object_positions_m[0])
    np.testing.assert_allclose(seen.object_positions_m[0], centres[0], atol=0.01)
    # the bottom third's point sits ~5 cm low (what pushed the search to lift a held cup); base + rest rise reads
    # within 1.5 cm: the base is a quantile of the mask's heights, and the whole cup's mask at rest (top face
    # included) puts it ~1 cm higher above the true base than the bottom third's does (1.2 cm at this camera)
    assert old.object_positions_m[1, 2] < centres[1, 2] - 0.04
    assert seen.object_positions_m[1, 2] == pytest.approx(centres[1, 2], abs=0.015)
    # its pixel is that point's projection: the pixel reward's error at the held row halves
    np.testing.assert_allclose(seen.object_pixels[1], cam.project(seen.object_positions_m[1:2])[0], atol=1e-9)
    true_px = cam.project(centres[1:2])[0]
    assert np.linalg.norm(seen.object_pixels[1] - true_px) < 0.5 * np.linalg.norm(old.object_pixels[1] - true_px)
    # the grasp check: the base rose with the hand, and the centre is within reach of it (the low point was not)
    assert seen.holding.tolist() == [False, True]
    assert old.holding.tolist() == [False, False]


def test_the_observer_records_the_size_of_a_pixel_at_the_object():
    cam = oblique_camera()
    rollout, centres = lift_rollout(cam)
    seen = CameraObserver(Red(), cam, "cup").observe(rollout, np.array([0.0, 1.0])).rollout
    scale = seen.object_m_per_px
    assert scale is not None and scale.shape == (2,)
    # depth along the optical axis over fx, over the smaller share of a vertical move (cos elevation) or of one
    # along the table toward the camera (sin elevation) that crosses the line of sight; the observed point is
    # ~2 cm of the centre (the held row's lies behind it), ~1 m away: < 5 %
    ray = centres - EYE_M
    depth = ray @ cam.world_from_camera[:3, 2]
    sin_elev = -ray[:, 2] / np.linalg.norm(ray, axis=1)
    share = np.minimum(sin_elev, np.sqrt(1 - sin_elev**2))
    np.testing.assert_allclose(scale, depth / F_PX / share, rtol=0.05)
    # a vertical move of one scale's length shifts the true centre's pixel by at least one pixel
    for i in range(2):
        up = centres[i] + [0.0, 0.0, scale[i]]
        assert np.linalg.norm(cam.project(up[None])[0] - cam.project(centres[i : i + 1])[0]) >= 0.97
    assert rollout.object_m_per_px is None  # a rollout the camera observer did not report carries none
