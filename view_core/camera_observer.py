"""What the robot's own camera says a rollout did to the object (``LearnConfig.observer = "camera"``).

The paper's reward is agent-agnostic: the object's track in the human's video against its track in the robot's,
through the same detector. ``CameraObserver.observe(rollout)`` reads only the rollout's RGB-D views on arrival at
each waypoint (``RolloutResult.waypoint_rgb`` / ``waypoint_depth_m``) and the robot's own hand positions, and
returns the rollout as the camera reports it: the simulator's object positions, pixels and holding flags replaced
by measurements. The same code serves a simulated and a real camera; nothing here knows which.

Per waypoint row i:

- the object: the object detector's detections named ``tag`` (the prior's tag); with several, the one nearest the
  previous row's pixel (the most confident at the first row). Its pixel is the mask centroid (box centre without a
  mask); its 3-D point is the pixel deprojected at the median valid depth under its mask (``depth_at`` at the pixel
  without one), then moved half its visible width further along the viewing ray (``object_depth_rule``, as prior
  extraction does: depth sees the surface facing the camera, a round object's centre lies behind it).
- a closed hand's object (``held_height = "base_rise"``): the palm hides the top of what the fingers hold, so its
  mask is the lower part and that point sits low. At a row whose gripper command is closed, the object's height is
  its visible base (below) raised by the base-to-centre height row 0 showed at rest, unoccluded; its pixel is that
  point projected (docs/decisions.md#observer.held_height).
- occlusion: a row where the tag is not detected (the arm hides it) or has no depth takes the pixel and point of
  the nearest row where it was measured (the earlier one on a tie) and is flagged in ``occluded``; a rollout in
  which it is never measured is ``object_lost`` (its rewards are the reward's bound).
- holding (the explorers' grasp signal): the robot checks each grasp by lifting the closed hand a few centimetres
  before the grasp row's view (``Robot.execute(waypoint_frames=True)``). At the grasp row g (the first row whose
  gripper command closes) the grasp held when the object is within ``reach_m`` of the hand and its lowest visible
  point (the ``bottom_quantile`` of its mask pixels' heights, deprojected: the base a lifted object shows, where its
  centroid would sink as the fingers hide its top) rose at least ``rise_m`` above where it was at the row before; at a
  later row i, while the gripper stays closed, when it held at g and the object's position relative to the hand is
  still what it was at g, within ``follow_tol_m`` (it moved with the hand). Rows before the grasp and after a release
  are not held. (A closed hand that pushes an object along the table keeps it in front of its fingers: moving with the
  hand alone does not tell holding from pushing, rising does.) Where the robot reports its gripper's own sense
  (``RolloutResult.fingers_blocked``: the closed fingers stopped on something, as a Robotiq's object detection says),
  a row whose fingers closed fully holds nothing, whatever the camera shows (``gripper_sense``): a cup that slipped
  out of a rim pinch and lies beside the closed hand, pushed along by it, otherwise reads as held
  (docs/decisions.md#observer.grasp_check).

Which rows are viewed (``rows_to_view``, what the learn loop asks the robot to render): rendering is most of a
viewed rollout's cost, and the approach rows of a plan cannot move the object. Row 0 (the start, the object at
rest) and every row from the first that may touch the object: the first whose gripper is closed or closes, or
whose straight path from the previous row (from home for row 0) comes within ``clearance_m`` of the object's
estimate (the prior's object start). The rows in between are where row 0 saw the object.

The observed rollout's ``object_m_per_px`` is (M,) per row how far, in metres, the object must move in its least
visible direction to shift one pixel: a move across the line of sight shifts depth / fx per pixel; a vertical one
shows the cosine of the viewing ray's elevation of itself, one along the table toward the camera its sine; the scale
is depth / fx over the smaller share. It turns a pixel reward's distance into the object error it can hide (the
paper arm's done test, docs/decisions.md#split.done_on).

``object_start_m`` / ``object_final_m`` are the first and last rows' points (the first row is the plan's start,
before anything touched the object). The physical judge keeps reading the simulator's state (evaluation only).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from pydantic import Field

from view_core.errors import ShapeError
from view_core.interfaces import ObjectDetection, ObjectDetector
from view_core.model import Box, Camera, Plan, RolloutResult
from view_core.params import Params
from view_core.recording import depth_at

__all__ = ["CameraObserver", "CameraObserverConfig", "Observation", "object_point"]


class CameraObserverConfig(Params):
    """Thresholds of the camera's rollout observation (module docstring); metres and pixels."""

    depth_radius_px: int = Field(3, ge=0, le=50, description="depth_at window for box-only detections, px")
    object_depth_rule: Literal["centre_behind_surface", "surface"] = Field(
        "centre_behind_surface", description="the object's 3-D point: its centre behind the visible surface, or it"
    )
    held_height: Literal["base_rise", "visible"] = Field(
        "base_rise", description="a closed hand's object: its visible base + row 0's base-to-centre rise, or its mask's"
    )
    reach_m: float = Field(0.08, gt=0, le=1.0, description="a grasp holds only an object this close to the hand, m")
    rise_m: float = Field(
        0.015, ge=0, le=1.0, description="a checked grasp held when the object's base rose this far with the hand, m"
    )
    bottom_quantile: float = Field(
        0.05, ge=0, le=0.5, description="the object's base: this quantile of its mask pixels' heights"
    )
    clearance_m: float = Field(
        0.12, ge=0, le=10.0, description="rows whose path stays this far from the object are not viewed, m"
    )
    follow_tol_m: float = Field(
        0.03, gt=0, le=1.0, description="how far the object may shift relative to the hand and still be held, m"
    )
    gripper_sense: bool = Field(
        True, description="a closed hand whose fingers closed fully (the robot's fingers_blocked) holds nothing"
    )


def object_point(
    det: ObjectDetection,
    depth_m: np.ndarray,
    camera: Camera,
    *,
    rule: Literal["centre_behind_surface", "surface"] = "centre_behind_surface",
    radius_px: int = 3,
) -> tuple[np.ndarray, np.ndarray]:
    """(pixel (2,), point (3,) base frame metres, NaN without depth) of one detection in a depth image (H, W)."""
    box = np.asarray(det.box_px, dtype=np.float64)
    if det.centroid_px is not None:
        pixel = np.asarray(det.centroid_px, dtype=np.float64).reshape(2)
    else:
        pixel = np.array([(box[0] + box[2]) / 2.0, (box[1] + box[3]) / 2.0])
    if det.mask is not None:
        d = depth_m[np.asarray(det.mask, dtype=bool)]
        d = d[np.isfinite(d)]
        z = float(np.median(d)) if d.size else float("nan")
    else:
        z = float(depth_at(depth_m, pixel[None, :], radius_px=radius_px)[0])
    if not np.isfinite(z):
        return pixel, np.full(3, np.nan)
    point = camera.deproject(pixel[None, :], np.array([z]))[0]
    if rule == "centre_behind_surface":
        width_m = min((box[2] - box[0]) * z / camera.fx_px, (box[3] - box[1]) * z / camera.fy_px)
        ray = point - camera.world_from_camera[:3, 3]
        norm = float(np.linalg.norm(ray))
        if width_m > 0 and norm > 0:
            point = point + ray * (width_m / 2.0 / norm)
    return pixel, np.asarray(point, dtype=np.float64)


@dataclass(frozen=True, kw_only=True)
class Observation:
    """A rollout as the camera reports it (``rollout``) and, per row (M,), the viewed rows the object was hidden at."""

    rollout: RolloutResult
    occluded: np.ndarray


def _segment_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    """The distance, metres, from point p (3,) to the segment a-b."""
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(a + t * ab - p))


def _fill_nearest(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Rows not ``known`` take the nearest known row's value (the earlier on a tie)."""
    out = values.copy()
    idx = np.flatnonzero(known)
    for i in np.flatnonzero(~known):
        out[i] = values[idx[np.argmin(np.abs(idx - i) * 2 + (idx > i))]]
    return out


class CameraObserver:
    """Measures the object named ``tag`` in a rollout's waypoint views with ``detector`` (module docstring)."""

    def __init__(
        self, detector: ObjectDetector, camera: Camera, tag: str, config: CameraObserverConfig | None = None
    ) -> None:
        self.detector = detector
        self.camera = camera
        self.tag = tag
        self.config = config or CameraObserverConfig()

    def _pick(self, dets: list[ObjectDetection], last_px: np.ndarray | None) -> ObjectDetection | None:
        mine = [d for d in dets if d.tag == self.tag]
        if not mine:
            return None
        if last_px is None or len(mine) == 1:
            return mine[0]

        def dist(d: ObjectDetection) -> float:
            b = np.asarray(d.box_px, dtype=np.float64)
            c = d.centroid_px if d.centroid_px is not None else np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2])
            return float(np.linalg.norm(np.asarray(c, dtype=np.float64) - last_px))

        return min(mine, key=dist)

    def rows_to_view(self, plan: Plan, home_m: np.ndarray, object_m: np.ndarray, workspace: Box) -> np.ndarray:
        """(K,) the rows of ``plan`` to render (module docstring); ``object_m`` (3,) the object's estimate."""
        pos = workspace.clip(np.asarray(plan.positions_m, dtype=np.float64))
        obj = np.asarray(object_m, dtype=np.float64).reshape(3)
        n = pos.shape[0]
        first, prev = n - 1, np.asarray(home_m, dtype=np.float64).reshape(3)
        for i in range(n):
            if plan.gripper[i] >= 0.5 or _segment_distance(prev, pos[i], obj) <= self.config.clearance_m:
                first = i
                break
            prev = pos[i]
        return np.unique(np.r_[0, np.arange(first, n)]).astype(np.int64)

    def measure(self, rgb: np.ndarray, depth_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, 2) pixels, (M, 3) points and (M,) base heights (metres) of the tag in views (M, H, W, 3) /
        (M, H, W); NaN where unseen (a base height also where the detection has no mask).
        """
        m = rgb.shape[0]
        pixels, points, bottoms = np.full((m, 2), np.nan), np.full((m, 3), np.nan), np.full(m, np.nan)
        last: np.ndarray | None = None
        cfg = self.config
        for i in range(m):
            det = self._pick(list(self.detector.detect(rgb[i])), last)
            if det is None:
                continue
            pixel, point = object_point(
                det, depth_m[i], self.camera, rule=cfg.object_depth_rule, radius_px=cfg.depth_radius_px
            )
            pixels[i], points[i], last = pixel, point, pixel
            bottoms[i] = self._bottom(det, depth_m[i])
        return pixels, points, bottoms

    def _bottom(self, det: ObjectDetection, depth_m: np.ndarray) -> float:
        if det.mask is None:
            return float("nan")
        rows, cols = np.nonzero(np.asarray(det.mask, dtype=bool))
        d = depth_m[rows, cols].astype(np.float64)
        ok = np.isfinite(d)
        if not ok.any():
            return float("nan")
        uv = np.stack([cols[ok] + 0.5, rows[ok] + 0.5], axis=1)
        return float(np.quantile(self.camera.deproject(uv, d[ok])[:, 2], self.config.bottom_quantile))

    def observe(self, rollout: RolloutResult, gripper: np.ndarray) -> Observation:
        """The rollout as the camera reports it; ``gripper`` (M,) the plan's commands in [0, 1]."""
        rgb, depth = rollout.waypoint_rgb, rollout.waypoint_depth_m
        if rgb is None or depth is None:
            raise ShapeError(
                "CameraObserver.observe: the rollout has no waypoint views; execute the plan with waypoint_frames=True"
            )
        m = len(rollout)
        g = np.asarray(gripper, dtype=np.float64).reshape(-1)
        if g.shape != (m,):
            raise ShapeError(f"CameraObserver.observe: gripper expected ({m},), got {g.shape}")
        rows = np.arange(m) if rollout.view_rows is None else np.asarray(rollout.view_rows)
        if rows.size == 0 or rows[0] != 0:
            raise ShapeError(f"CameraObserver.observe: the views must include row 0, got rows {rows.tolist()}")
        viewed_px, viewed_m, viewed_base = self.measure(rgb, depth)
        if self.config.held_height == "base_rise":
            self._raise_held(viewed_px, viewed_m, viewed_base, g[rows] >= 0.5)
        # a row not viewed is where the last viewed row before it saw the object (rows_to_view)
        last = np.searchsorted(rows, np.arange(m), side="right") - 1
        pixels, points, base_z = viewed_px[last], viewed_m[last], viewed_base[last]
        viewed = np.zeros(m, dtype=bool)
        viewed[rows] = True
        seen = np.all(np.isfinite(points), axis=1)
        occluded = ~seen & viewed
        lost = not seen.any()
        if lost:  # never seen: placeholders only (a lost object's rewards are the bound; nothing is held)
            points = np.tile(np.asarray(rollout.ee_positions_m[0], dtype=np.float64), (m, 1))
            pixels = self.camera.project(points)
        else:
            points = _fill_nearest(points, seen)
            pixels = _fill_nearest(pixels, seen)
        base_z = _fill_nearest(base_z, np.isfinite(base_z)) if np.isfinite(base_z).any() else points[:, 2]
        holding = self._holding(points, base_z, np.asarray(rollout.ee_positions_m), g)
        if self.config.gripper_sense and rollout.fingers_blocked is not None:
            holding &= rollout.fingers_blocked
        observed = replace(
            rollout,
            object_positions_m=points,
            object_pixels=pixels,
            holding=holding & (not lost),
            object_start_m=points[0],
            object_final_m=points[-1],
            object_lost=lost,
            object_m_per_px=self._m_per_px(points),
        )
        return Observation(rollout=observed, occluded=occluded)

    def _raise_held(self, pixels: np.ndarray, points: np.ndarray, base_z: np.ndarray, closed: np.ndarray) -> None:
        """In place, at the viewed rows (K,) under a ``closed`` hand: height = visible base + row 0's rise."""
        rise = float(points[0, 2] - base_z[0])
        if not np.isfinite(rise):
            return  # row 0 did not measure the object's rest shape: nothing to raise from
        ok = closed & np.isfinite(base_z) & np.all(np.isfinite(points), axis=1)
        if ok.any():
            points[ok, 2] = base_z[ok] + rise
            pixels[ok] = self.camera.project(points[ok])

    def _m_per_px(self, points_m: np.ndarray) -> np.ndarray:
        """(M,) metres of the least visible motion per pixel at each row's point (M, 3) (module docstring)."""
        R, t = self.camera.world_from_camera[:3, :3], self.camera.world_from_camera[:3, 3]
        across = ((points_m - t) @ R)[:, 2] / self.camera.fx_px  # a motion across the line of sight, per pixel
        ray = points_m - t
        ray = ray / np.maximum(np.linalg.norm(ray, axis=1, keepdims=True), 1e-12)
        # the share of a vertical motion (cos elevation) or of one along the table toward the camera (sin
        # elevation) that crosses the line of sight; the smaller one
        share = np.minimum(np.hypot(ray[:, 0], ray[:, 1]), np.abs(ray[:, 2]))
        return np.asarray(across / np.maximum(share, 1e-3), dtype=np.float64)

    def _holding(self, obj_m: np.ndarray, base_z: np.ndarray, ee_m: np.ndarray, gripper: np.ndarray) -> np.ndarray:
        m = obj_m.shape[0]
        held = np.zeros(m, dtype=bool)
        closed = gripper >= 0.5
        cfg = self.config
        g: int | None = None
        grasped = False
        for i in range(m):
            if not closed[i]:
                g = None
                continue
            if g is None:
                g = i
                near = float(np.linalg.norm(obj_m[g] - ee_m[g])) <= cfg.reach_m
                grasped = near and float(base_z[g] - base_z[max(i - 1, 0)]) >= cfg.rise_m
            offset_g = obj_m[g] - ee_m[g]
            held[i] = grasped and float(np.linalg.norm((obj_m[i] - ee_m[i]) - offset_g)) <= cfg.follow_tol_m
        return held
