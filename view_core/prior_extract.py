"""Prior extraction from an RGB-D recording (paper section 4.1-4.2, Algorithm 2): hand path, contact, tag, object track.

``extract_prior(DIR)`` reads a ``viewil-rgbd`` recording (``view_core.recording``) frame by frame and returns a
``PriorExtraction``: the dense ``Prior`` (one sample per frame, robot base frame), its compressed waypoints and the
per-frame flags. Detectors and the compressor are plugins, created through the ``Registry`` by name (``marker``,
``color``, ``squishe`` by default) or passed as instances.

Per frame (one pass, one frame in memory at a time):

1. Hand: the hand detector's most confident hand (box, wrist pixel). The wrist in 3-D is the wrist pixel
   deprojected through the recording's camera (intrinsics, ``base_from_camera``) at a depth read by
   ``wrist_depth_rule``: ``"back_surface"`` (default) the farthest surface around the pixel
   (``back_surface_depth``: a window of ``back_radius`` times the hand box's smaller side, the depths within
   ``back_tol_m`` of its ``back_quantile``, a plane fitted to them read at the pixel), then moved ``palm_depth_m``
   further along the viewing ray: a palm facing the camera is behind what it holds (and its fingers), and the
   wrist (the palm's centre) is half the palm's thickness behind its visible surface (1.3 cm: the simulated
   glove's; a real user measures their glove). ``"surface"``: ``depth_at(depth, wrist,
   radius_px=depth_radius_px)`` (holes are never 0 m) at the pixel itself. No hand: flagged ``hand_missing``; a
   hand without depth: flagged ``hand_no_depth``; both are interpolated linearly in time (held at the ends),
   never dropped.
2. Objects: the object detector on the whole frame; one detection per name (the most confident, or with several,
   the one nearest that name's last pixel). Its pixel is the detection's centroid (box centre without one); its
   depth the median of the valid depths under its mask (``depth_at`` at the pixel without a mask); its 3-D point the
   pixel deprojected at that depth, then (``object_depth_rule = "centre_behind_surface"``, the default) moved away
   from the camera along its viewing ray by half its visible width: depth sees the surface facing the camera, and a
   round object's centre lies its radius behind it; the visible width is the smaller of the box's width and height
   in metres (px * depth / fx, fy), a round object's diameter. ``"surface"`` keeps the surface point (flat objects
   seen face on). ``wrist_depth_rule`` applies the same rule to the wrist with the hand box (off by default: a hand
   is flatter than it is wide). The hand-object gap is the 3-D distance from the wrist to the nearest of (up to
   ``max_gap_points``) deprojected mask pixels.

Contact (the demonstrator touches an object), per object name, from proximity and the object's motion:

- proximity with hysteresis: a "near" run starts when the gap falls to ``near_on_m`` and lasts while it stays under
  ``near_off_m``; a frame without a gap (hand or object not seen: typically the hand hides the object) keeps the
  state for at most ``hold_s`` seconds;
- motion: a near run is a contact only if the object moves during it: its 3-D point leaves its position at the run's
  start (median of the ``rest_frames`` last points seen up to the start) by at least ``moved_m``. A hand resting
  beside an object that does not move (a distractor) is not in contact;
- onset and release: the run is trimmed to the object's motion (from its first frame ``moved_m`` away from the start
  position to its last frame ``moved_m`` away from the end position), then extended outwards while the wrist's
  position relative to the object (wrist minus object point) stays within ``grip_tol_m`` of what it was at the
  motion's first (last) frame: a holding hand keeps its place on the object while both are still, before the lift and
  after the put-down; an approaching or retreating hand does not. Frames without both points extend it too;
- motion timing (``contact_timing = "motion"``, the default): onset is then moved to the object's motion onset in the
  image, the last frame (walking back from the 3-D motion's first frame) whose pixel is within ``still_px`` (0.75 px)
  of its rest pixel before the run (the grasp is complete by the frame before the object visibly moves); release to
  its motion end, the frame before the first one (from the 3-D motion's last frame) within ``still_px`` of its rest
  pixel after the run. The 2-D track is far less noisy than depth; a grasp completes as the object starts to move and
  a release begins as it stops (a hand that closes or opens on a still object is not yet, or no longer, holding it).
  Kept: the grip extension at a video's first or last frame (a hand still holding then). Measured on simulated
  demonstrations (``benchmarks/video_prior.py``, 150 recordings): onset -2 to +2 frames, release 0 to +1 (the frame
  after the last still one gave -1 to +3: 144 of 150 within 2 frames); the grip extension alone was 9-10 frames early
  at onset and 2-8 late at a release. A hand that holds an object still before lifting it is counted from the lift:
  ``"grip"`` keeps the grip extension for such videos;
- minimum duration: a contact shorter than ``min_contact_s`` is dropped.

The contact channel is the union over names; ``gripper`` (the robot's command) is ``contact`` as 0/1.

Tag (Algorithm 2): in every contact frame with a hand, anchor boxes centred on the hand box, of each size in
``anchor_scales`` (times the hand box's size) and each aspect ratio (width / height) in ``anchor_aspects``, clipped to
the image, are cropped and passed to the object detector; every name found in a crop counts once. The tag is the name
counted most often (ties: the larger summed score, then the name).

Object track: the tag's full-frame detections over the whole video, pixels and 3-D. Frames without a detection of
the tag (the hand occludes it) are interpolated linearly in time (held at the ends) and flagged ``object_occluded``;
frames with a detection but no depth under it are interpolated in 3-D and flagged ``object_no_depth``.

Compression: the dense hand trajectory is compressed by the compressor (default ``squishe``, which keeps the grasp
and release) to waypoints: ``PriorExtraction.waypoints`` is ``prior.take(kept)``. Detection runs on every frame (the
contact rule needs every frame's hand and objects), so "detect only where needed" buys nothing here.

Errors (``RecordingError`` naming the recording folder, besides the recording's own errors): no hand detected in any
frame; no contact; no object found in the anchor boxes of the contact frames; the tag never detected in a full frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from view_core.errors import RecordingError, ShapeError
from view_core.interfaces import (
    Compressor,
    HandDetection,
    HandDetector,
    ObjectDetection,
    ObjectDetector,
    detect_in_frame,
)
from view_core.model import Camera, ObjectTrack, Prior, Trajectory
from view_core.params import Params
from view_core.recording import Recording, depth_at, open_recording
from view_core.registry import Registry
from view_core.split import contact_intervals

__all__ = [
    "PriorExtractionConfig",
    "PriorExtraction",
    "ContactInterval",
    "anchor_boxes",
    "contact_from_gaps",
    "interpolate_missing",
    "visible_width_m",
    "back_surface_depth",
    "behind_surface",
    "extract_prior",
]


class PriorExtractionConfig(Params):
    """The thresholds of prior extraction (module docstring): distances in metres, times in seconds, pixels."""

    depth_radius_px: int = Field(3, ge=0, le=50, description="depth_at window for the wrist and box-only objects, px")
    near_on_m: float = Field(0.06, gt=0, le=1.0, description="a near run starts at this wrist-object gap, m")
    near_off_m: float = Field(0.09, gt=0, le=1.0, description="a near run ends above this gap, m (>= near_on_m)")
    hold_s: float = Field(0.5, ge=0, le=10.0, description="an unseen gap keeps the near state this long, s")
    moved_m: float = Field(0.03, gt=0, le=1.0, description="the object must move this far for a contact, m")
    rest_frames: int = Field(3, ge=1, le=100, description="frames whose median is the object's rest position")
    grip_tol_m: float = Field(
        0.01, ge=0, le=1.0, description="how far the wrist may move on the object and still hold it, m"
    )
    contact_timing: Literal["motion", "grip"] = Field(
        "motion",
        description="onset and release: the object's motion onset and end in the image, or the grip extension",
    )
    still_px: float = Field(
        0.75, gt=0, le=100.0, description="the object's pixel within this of its rest pixel is still, px"
    )
    min_contact_s: float = Field(0.15, ge=0, le=60.0, description="shorter contacts are dropped, s")
    anchor_scales: tuple[float, ...] = Field(
        (1.0, 1.5, 2.0, 3.0), min_length=1, description="anchor box sizes, in hand box sizes"
    )
    anchor_aspects: tuple[float, ...] = Field((0.5, 1.0, 2.0), min_length=1, description="anchor width / height")
    max_gap_points: int = Field(256, ge=1, le=100_000, description="mask pixels used for the hand-object gap")
    object_depth_rule: Literal["centre_behind_surface", "surface"] = Field(
        "centre_behind_surface",
        description="an object's 3-D point: its visible surface, or its centre half its visible width (m) behind it",
    )
    wrist_depth_rule: Literal["back_surface", "centre_behind_surface", "surface"] = Field(
        "back_surface",
        description="the wrist's depth: the farthest surface around its pixel (a held object is in front of the "
        "palm), the surface at its pixel, or that moved half the hand box's visible width (m) behind",
    )
    back_radius: float = Field(
        0.25, gt=0, le=2.0, description="back_surface: window radius around the wrist, in hand box sides (smaller)"
    )
    back_quantile: float = Field(0.97, gt=0, le=1, description="back_surface: the window's back surface depth quantile")
    back_tol_m: float = Field(0.02, gt=0, le=1.0, description="back_surface: depths this near that quantile are it, m")
    palm_depth_m: float = Field(
        0.013,
        ge=0,
        le=0.2,
        description="back_surface: the wrist lies this far behind the surface seen, along the ray, m (calibrated)",
    )

    @model_validator(mode="after")
    def _check(self) -> PriorExtractionConfig:
        if self.near_off_m < self.near_on_m:
            raise ValueError(f"near_off_m ({self.near_off_m}) must be >= near_on_m ({self.near_on_m})")
        if any(not (0 < s <= 100) for s in self.anchor_scales + self.anchor_aspects):
            raise ValueError("anchor_scales and anchor_aspects must lie in (0, 100]")
        return self


@dataclass(frozen=True, kw_only=True)
class ContactInterval:
    """Frames ``first``..``last`` (inclusive) in contact with the object named ``name``."""

    first: int
    last: int
    name: str


@dataclass(frozen=True, kw_only=True)
class PriorExtraction:
    """What ``extract_prior`` found in one recording.

    prior: the dense prior, one sample per frame (hand: wrist path, contact, gripper = contact; obj: the tag's track
    with pixels), metres in the robot base frame; kept: (K,) int64 frame indices of the compressed waypoints;
    waypoints: ``prior.take(kept)``; hand_boxes_px: (N, 4) x0, y0, x1, y1, NaN where no hand; wrist_px: (N, 2)
    interpolated where no hand; object_boxes_px: (N, 4) the tag's boxes, NaN where occluded; flags, (N,) bool each:
    hand_missing (no hand detected), hand_no_depth (a hand but no depth at its wrist), object_occluded (no detection
    of the tag), object_no_depth (a detection but no depth under it); tag_counts: name -> anchor crops it was found
    in; contacts: the contact intervals and their objects; n_tag_frames: contact frames whose anchors were searched.
    """

    recording: Path
    camera: Camera
    config: PriorExtractionConfig
    prior: Prior
    kept: np.ndarray
    waypoints: Prior
    hand_boxes_px: np.ndarray
    wrist_px: np.ndarray
    object_boxes_px: np.ndarray
    hand_missing: np.ndarray
    hand_no_depth: np.ndarray
    object_occluded: np.ndarray
    object_no_depth: np.ndarray
    tag_counts: dict[str, int] = field(default_factory=dict)
    contacts: tuple[ContactInterval, ...] = ()
    n_tag_frames: int = 0

    @property
    def tag(self) -> str:
        return self.prior.tag

    def __len__(self) -> int:
        return len(self.prior)

    def summary(self) -> dict[str, Any]:
        """JSON-ready: tag, waypoints ({t_s, position_m, contact}), object_track ({times_s, pixels, positions_m}),
        the flags as frame lists, tag counts and contact intervals.
        """
        wp = self.waypoints.hand
        obj = self.prior.obj
        pixels = obj.pixels if obj.pixels is not None else np.full((len(self), 2), np.nan)
        return {
            "recording": str(self.recording),
            "tag": self.tag,
            "n_frames": len(self),
            "waypoints": [
                {"frame": int(k), "t_s": float(t), "position_m": [float(v) for v in p], "contact": bool(c)}
                for k, t, p, c in zip(self.kept, wp.times_s, wp.positions_m, wp.contact, strict=True)
            ],
            "object_track": {
                "times_s": obj.times_s.tolist(),
                "pixels": pixels.tolist(),
                "positions_m": obj.positions_m.tolist(),
                "occluded": self.object_occluded.tolist(),
            },
            "contacts": [{"first": c.first, "last": c.last, "object": c.name} for c in self.contacts],
            "tag_counts": dict(sorted(self.tag_counts.items())),
            "hand_missing_frames": np.flatnonzero(self.hand_missing).tolist(),
            "object_occluded_frames": np.flatnonzero(self.object_occluded).tolist(),
        }


# pure helpers --------------------------------------------------------------------------------------------------------
def anchor_boxes(
    hand_box_px: np.ndarray, *, scales: tuple[float, ...], aspects: tuple[float, ...], width_px: int, height_px: int
) -> np.ndarray:
    """Anchor boxes around a hand box (4,) x0, y0, x1, y1 -> (A, 4) integer pixel edges, clipped to the image.

    Each anchor is centred on the hand box; its area is ``scale**2`` times the hand box's and its width / height is
    ``aspect`` (aspect 1 keeps the hand box's own shape). Anchors that clip to nothing are left out.
    """
    b = np.asarray(hand_box_px, dtype=np.float64).reshape(-1)
    if b.shape != (4,) or not np.all(np.isfinite(b)):
        raise ShapeError(f"anchor_boxes: hand_box_px expected (4,) finite x0, y0, x1, y1, got {b.tolist()}")
    cx, cy = (b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0
    w, h = max(b[2] - b[0], 1.0), max(b[3] - b[1], 1.0)
    out = []
    for s in scales:
        for a in aspects:
            aw, ah = s * w * np.sqrt(a), s * h / np.sqrt(a)
            x0 = int(np.clip(np.floor(cx - aw / 2), 0, width_px))
            x1 = int(np.clip(np.ceil(cx + aw / 2), 0, width_px))
            y0 = int(np.clip(np.floor(cy - ah / 2), 0, height_px))
            y1 = int(np.clip(np.ceil(cy + ah / 2), 0, height_px))
            if x1 > x0 and y1 > y0:
                out.append((x0, y0, x1, y1))
    return np.array(out, dtype=np.int64).reshape(-1, 4)


def interpolate_missing(times_s: np.ndarray, values: np.ndarray, missing: np.ndarray) -> np.ndarray:
    """values: (N, D) with rows ``missing`` (N,) bool unknown -> a copy with those rows interpolated linearly in time
    from the known rows (held constant before the first and after the last). Needs at least one known row.
    """
    t = np.asarray(times_s, dtype=np.float64)
    v = np.array(values, dtype=np.float64, copy=True)
    m = np.asarray(missing, dtype=bool)
    known = ~m
    if not known.any():
        raise ShapeError("interpolate_missing: every row is missing; nothing to interpolate from")
    if m.any():
        for d in range(v.shape[1]):
            v[m, d] = np.interp(t[m], t[known], v[known, d])
    return v


def _hysteresis(times_s: np.ndarray, gap_m: np.ndarray, cfg: PriorExtractionConfig) -> np.ndarray:
    near = np.zeros(gap_m.shape[0], dtype=bool)
    state = False
    last_seen = -np.inf
    for i, g in enumerate(gap_m):
        if np.isnan(g):
            if state and times_s[i] - last_seen > cfg.hold_s:
                state = False
        else:
            state = bool(g <= (cfg.near_off_m if state else cfg.near_on_m))
            last_seen = times_s[i]
        near[i] = state
    return near


def _rest(points: np.ndarray, indices: np.ndarray) -> np.ndarray | None:
    valid = points[indices]
    valid = valid[np.all(np.isfinite(valid), axis=1)]
    return None if valid.shape[0] == 0 else np.asarray(np.median(valid, axis=0))


def _holds(rel: np.ndarray, ref: np.ndarray, tol_m: float) -> bool:
    """The wrist (relative to the object) is still where it held it, or unknown."""
    return bool(not np.all(np.isfinite(rel)) or np.linalg.norm(rel - ref) <= tol_m)


def _still_frame(pixels: np.ndarray, rest: np.ndarray | None, frames: range, still_px: float) -> int | None:
    """The first of ``frames`` whose pixel is known and within ``still_px`` of ``rest``, or None."""
    if rest is None:
        return None
    for i in frames:
        if np.all(np.isfinite(pixels[i])) and float(np.linalg.norm(pixels[i] - rest)) < still_px:
            return i
    return None


def _motion_bounds(
    pixels_px: np.ndarray,
    run: tuple[int, int],
    core: tuple[int, int],
    grip: tuple[int, int],
    n: int,
    cfg: PriorExtractionConfig,
) -> tuple[int, int]:
    """Onset and release from the object's pixel track (module docstring), given the near run, the motion core
    and the grip extension (first, last frames).
    """
    px = np.asarray(pixels_px, dtype=np.float64)
    (a, b), (core_first, core_last), (first, last) = run, core, grip
    seen = np.flatnonzero(np.all(np.isfinite(px[a : b + 1]), axis=1)) + a
    start = _rest(px, np.arange(max(0, a - cfg.rest_frames + 1), a + 1))
    if start is None and seen.size:
        start = _rest(px, seen[: cfg.rest_frames])
    end = _rest(px, np.arange(b, min(n, b + cfg.rest_frames)))
    if end is None and seen.size:
        end = _rest(px, seen[-cfg.rest_frames :])
    if first > 0:  # a hand already on the object when the video starts keeps its grip extension
        still = _still_frame(px, start, range(core_first, a - 1, -1), cfg.still_px)
        if still is not None:
            first = min(still, core_first)
    if last < n - 1:  # a hand still on the object when the video ends keeps it
        still = _still_frame(px, end, range(core_last, b + 1), cfg.still_px)
        if still is not None:
            last = max(still - 1, core_last)
    return first, last


def contact_from_gaps(
    times_s: np.ndarray,
    gap_m: np.ndarray,
    positions_m: np.ndarray,
    wrist_m: np.ndarray,
    config: PriorExtractionConfig,
    *,
    pixels_px: np.ndarray | None = None,
) -> list[tuple[int, int]]:
    """The contact intervals (first, last frame, inclusive) with one object, by the module docstring's rule.

    times_s: (N,) seconds; gap_m: (N,) wrist-to-object distance, metres, NaN where unknown; positions_m: (N, 3) the
    object's 3-D point, NaN where unseen; wrist_m: (N, 3) the wrist, NaN where unknown; pixels_px: (N, 2) the
    object's pixel, NaN where unseen: with it, onset and release are the object's motion onset and end in the image
    (``still_px``); without it, the grip extension alone.
    """
    t = np.asarray(times_s, dtype=np.float64)
    gap = np.asarray(gap_m, dtype=np.float64)
    pos = np.asarray(positions_m, dtype=np.float64)
    wrist_m = np.asarray(wrist_m, dtype=np.float64)
    n = t.shape[0]
    if gap.shape != (n,) or pos.shape != (n, 3) or wrist_m.shape != (n, 3):
        raise ShapeError(
            f"contact_from_gaps: expected gap ({n},), positions and wrist ({n}, 3), got {gap.shape}, {pos.shape}, "
            f"{wrist_m.shape}"
        )
    cfg = config
    rel = wrist_m - pos  # the wrist relative to the object; NaN where either is unknown
    found: list[tuple[int, int]] = []
    for a, b in contact_intervals(_hysteresis(t, gap, cfg)):
        start = _rest(pos, np.arange(max(0, a - cfg.rest_frames + 1), a + 1))
        if start is None:  # unseen until the run began: its first points seen in the run
            start = _rest(pos, np.flatnonzero(np.all(np.isfinite(pos[a : b + 1]), axis=1))[: cfg.rest_frames] + a)
        end = _rest(pos, np.arange(b, min(n, b + cfg.rest_frames)))
        if end is None:
            seen = np.flatnonzero(np.all(np.isfinite(pos[a : b + 1]), axis=1)) + a
            end = _rest(pos, seen[-cfg.rest_frames :])
        if start is None or end is None:
            continue
        run = np.arange(a, b + 1)
        with np.errstate(invalid="ignore"):
            left_start = np.linalg.norm(pos[run] - start, axis=1) >= cfg.moved_m
            left_end = np.linalg.norm(pos[run] - end, axis=1) >= cfg.moved_m
        if not left_start.any():
            if np.linalg.norm(end - start) < cfg.moved_m:
                continue  # the object did not move: the hand only passed by
            core_first, core_last = a, b  # it moved while hidden the whole time
        else:
            core_first = int(run[np.argmax(left_start)])
            core_last = int(run[len(run) - 1 - np.argmax(left_end[::-1])]) if left_end.any() else core_first
            core_last = max(core_last, core_first)
        first, last = core_first, core_last
        known = np.flatnonzero(np.all(np.isfinite(rel[core_first : core_last + 1]), axis=1)) + core_first
        if known.size:
            while first > a and _holds(rel[first - 1], rel[known[0]], cfg.grip_tol_m):
                first -= 1
            while last < b and _holds(rel[last + 1], rel[known[-1]], cfg.grip_tol_m):
                last += 1
        else:
            first, last = a, b
        if pixels_px is not None:
            first, last = _motion_bounds(pixels_px, (a, b), (core_first, core_last), (first, last), n, cfg)
        if t[last] - t[first] + 1e-9 >= cfg.min_contact_s:
            found.append((first, last))
    return found


# per frame -----------------------------------------------------------------------------------------------------------
def _mask_points(det: ObjectDetection, depth: np.ndarray, camera: Camera, limit: int) -> tuple[np.ndarray, np.ndarray]:
    """The detection's pixel (2,) (centroid, else box centre) and its 3-D surface points (M, 3), M may be 0."""
    box = np.asarray(det.box_px, dtype=np.float64)
    pixel = (
        np.asarray(det.centroid_px, dtype=np.float64)
        if det.centroid_px is not None
        else np.array([(box[0] + box[2]) / 2.0, (box[1] + box[3]) / 2.0])
    )
    if det.mask is None:
        return pixel, np.zeros((0, 3))
    rows, cols = np.nonzero(det.mask)
    if rows.size > limit:
        pick = np.linspace(0, rows.size - 1, limit).astype(np.int64)
        rows, cols = rows[pick], cols[pick]
    d = depth[rows, cols].astype(np.float64)
    ok = np.isfinite(d)
    uv = np.stack([cols[ok] + 0.5, rows[ok] + 0.5], axis=1)
    return pixel, camera.deproject(uv, d[ok]) if ok.any() else np.zeros((0, 3))


def _object_depth(det: ObjectDetection, pixel: np.ndarray, depth: np.ndarray, radius_px: int) -> float:
    if det.mask is not None:
        d = depth[det.mask]
        d = d[np.isfinite(d)]
        if d.size:
            return float(np.median(d))
        return float("nan")
    return float(depth_at(depth, pixel[None, :], radius_px=radius_px)[0])


def visible_width_m(camera: Camera, box_px: np.ndarray, depth_m: float) -> float:
    """The smaller of a box's (x0, y0, x1, y1) width and height at ``depth_m``, in metres (pinhole: px * z / f)."""
    b = np.asarray(box_px, dtype=np.float64).reshape(4)
    return float(min((b[2] - b[0]) * depth_m / camera.fx_px, (b[3] - b[1]) * depth_m / camera.fy_px))


def back_surface_depth(
    depth_m: np.ndarray, pixel_px: np.ndarray, *, radius_px: int, quantile: float, tol_m: float
) -> float:
    """The depth, m, at ``pixel_px`` (2,) (u, v) of the farthest surface in the square window of ``radius_px``
    around it (NaN with no valid depth there); depth_m: (H, W) metres, NaN holes.

    The back surface is the window's valid depths within ``tol_m`` of their ``quantile``; a plane
    ``d = a + b (u - u0) + c (v - v0)`` is fitted to those pixels by least squares and read at the pixel (``a``), so
    a surface seen at a slant, or only on one side of the pixel, still gives the depth at the pixel itself; with
    fewer than 6 pixels, or pixels on one line, their median.
    """
    h, w = depth_m.shape
    u0, v0 = float(pixel_px[0]), float(pixel_px[1])
    cu, cv = int(np.floor(u0)), int(np.floor(v0))
    x0, x1 = max(cu - radius_px, 0), min(cu + radius_px + 1, w)
    y0, y1 = max(cv - radius_px, 0), min(cv + radius_px + 1, h)
    if x1 <= x0 or y1 <= y0:
        return float("nan")
    win = depth_m[y0:y1, x0:x1]
    ok = np.isfinite(win)
    if not ok.any():
        return float("nan")
    ref = float(np.quantile(win[ok], quantile))
    with np.errstate(invalid="ignore"):
        keep = ok & (np.abs(win - ref) <= tol_m)
    rows, cols = np.nonzero(keep)
    z = win[keep].astype(np.float64)
    if z.size >= 6:
        a = np.stack([np.ones(z.size), cols + x0 + 0.5 - u0, rows + y0 + 0.5 - v0], axis=1)
        coef, _, rank, _ = np.linalg.lstsq(a, z, rcond=None)
        if rank == 3:
            return float(np.clip(coef[0], z.min() - tol_m, z.max() + tol_m))
    return float(np.median(z))


def behind_surface(camera: Camera, point_m: np.ndarray, distance_m: float) -> np.ndarray:
    """point_m (3,) base frame moved ``distance_m`` further from the camera along its viewing ray."""
    p = np.asarray(point_m, dtype=np.float64)
    ray = p - camera.world_from_camera[:3, 3]
    norm = float(np.linalg.norm(ray))
    if not np.isfinite(distance_m) or distance_m <= 0 or norm == 0:
        return p
    return np.asarray(p + ray * (distance_m / norm))


def _choose(dets: list[ObjectDetection], last_px: np.ndarray | None) -> ObjectDetection:
    if len(dets) == 1 or last_px is None:
        return dets[0]

    def dist(d: ObjectDetection) -> float:
        b = np.asarray(d.box_px, dtype=np.float64)
        c = d.centroid_px if d.centroid_px is not None else np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2])
        return float(np.linalg.norm(np.asarray(c) - last_px))

    return min(dets, key=dist)


@dataclass
class _Tracks:
    """Per-frame measurements, filled frame by frame (N rows each)."""

    n: int
    hand_box: np.ndarray = field(init=False)
    wrist_px: np.ndarray = field(init=False)
    wrist_m: np.ndarray = field(init=False)
    objects: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.hand_box = np.full((self.n, 4), np.nan)
        self.wrist_px = np.full((self.n, 2), np.nan)
        self.wrist_m = np.full((self.n, 3), np.nan)

    def obj(self, name: str) -> dict[str, np.ndarray]:
        if name not in self.objects:
            self.objects[name] = {
                "pixel": np.full((self.n, 2), np.nan),
                "point": np.full((self.n, 3), np.nan),
                "box": np.full((self.n, 4), np.nan),
                "gap": np.full(self.n, np.nan),
                "score": np.full(self.n, np.nan),
            }
        return self.objects[name]


def _check_hand(owner: str, det: Any) -> HandDetection | None:
    if det is None:
        return None
    if not isinstance(det, HandDetection):
        raise ShapeError(f"{owner}.detect_frame returned {type(det).__name__}, expected a HandDetection or None")
    return det


def _measure(rec: Recording, hands: HandDetector, objects: ObjectDetector, cfg: PriorExtractionConfig) -> _Tracks:
    camera = rec.camera
    tr = _Tracks(len(rec))
    last_px: dict[str, np.ndarray] = {}
    for frame in rec:
        i = frame.index
        hand = _check_hand(type(hands).__name__, detect_in_frame(hands, frame))
        if hand is not None:
            box = tr.hand_box[i] = np.asarray(hand.box_px, dtype=np.float64)
            wrist = np.asarray(hand.wrist_px, dtype=np.float64).reshape(2)
            tr.wrist_px[i] = wrist
            if cfg.wrist_depth_rule == "back_surface":
                d = np.array(
                    [
                        back_surface_depth(
                            frame.depth_m,
                            wrist,
                            radius_px=max(1, round(cfg.back_radius * float(np.min(box[2:] - box[:2])))),
                            quantile=cfg.back_quantile,
                            tol_m=cfg.back_tol_m,
                        )
                    ]
                )
            else:
                d = depth_at(frame.depth_m, wrist[None, :], radius_px=cfg.depth_radius_px)
            if np.isfinite(d[0]):
                tr.wrist_m[i] = camera.deproject(wrist[None, :], d)[0]
                if cfg.wrist_depth_rule == "centre_behind_surface":
                    half = visible_width_m(camera, tr.hand_box[i], float(d[0])) / 2
                    tr.wrist_m[i] = behind_surface(camera, tr.wrist_m[i], half)
                elif cfg.wrist_depth_rule == "back_surface":
                    tr.wrist_m[i] = behind_surface(camera, tr.wrist_m[i], cfg.palm_depth_m)
        by_name: dict[str, list[ObjectDetection]] = {}
        for det in detect_in_frame(objects, frame):
            by_name.setdefault(det.tag, []).append(det)
        for name, dets in by_name.items():
            det = _choose(dets, last_px.get(name))
            pixel, surface = _mask_points(det, frame.depth_m, camera, cfg.max_gap_points)
            last_px[name] = pixel
            o = tr.obj(name)
            o["pixel"][i] = pixel
            o["box"][i] = np.asarray(det.box_px, dtype=np.float64)
            o["score"][i] = float(det.score)
            z = _object_depth(det, pixel, frame.depth_m, cfg.depth_radius_px)
            if np.isfinite(z):
                o["point"][i] = camera.deproject(pixel[None, :], np.array([z]))[0]
                if cfg.object_depth_rule == "centre_behind_surface":
                    o["point"][i] = behind_surface(camera, o["point"][i], visible_width_m(camera, det.box_px, z) / 2)
            if np.all(np.isfinite(tr.wrist_m[i])):
                pts = surface if surface.shape[0] else o["point"][i][None, :]
                if np.all(np.isfinite(pts)):
                    o["gap"][i] = float(np.min(np.linalg.norm(pts - tr.wrist_m[i], axis=1)))
    return tr


def _count_tags(
    rec: Recording, hand_box: np.ndarray, contact: np.ndarray, objects: ObjectDetector, cfg: PriorExtractionConfig
) -> tuple[dict[str, int], dict[str, float], int]:
    counts: dict[str, int] = {}
    scores: dict[str, float] = {}
    frames = [int(i) for i in np.flatnonzero(contact) if np.all(np.isfinite(hand_box[i]))]
    cam = rec.camera
    for i in frames:
        frame = rec.frame(i)
        for x0, y0, x1, y1 in anchor_boxes(
            hand_box[i],
            scales=cfg.anchor_scales,
            aspects=cfg.anchor_aspects,
            width_px=cam.width_px,
            height_px=cam.height_px,
        ):
            seen: dict[str, float] = {}
            for det in detect_in_frame(objects, frame.crop(int(x0), int(y0), int(x1), int(y1))):
                seen[det.tag] = max(seen.get(det.tag, 0.0), float(det.score))
            for name, score in seen.items():
                counts[name] = counts.get(name, 0) + 1
                scores[name] = scores.get(name, 0.0) + score
    return counts, scores, len(frames)


def _create(registry: Registry, family: str, plugin: Any, params: Mapping[str, Any] | None) -> Any:
    if isinstance(plugin, str):
        return registry.create(family, plugin, **dict(params or {}))
    return plugin


# the whole extraction ------------------------------------------------------------------------------------------------
def extract_prior(
    recording: str | Path | Recording,
    *,
    hand_detector: str | HandDetector = "marker",
    object_detector: str | ObjectDetector = "color",
    compressor: str | Compressor = "squishe",
    hand_params: Mapping[str, Any] | None = None,
    object_params: Mapping[str, Any] | None = None,
    compressor_params: Mapping[str, Any] | None = None,
    config: PriorExtractionConfig | None = None,
    registry: Registry | None = None,
) -> PriorExtraction:
    """The prior of the recording at ``recording`` (a folder, or an opened ``Recording``), by the module docstring.

    Plugins are given by name (created through ``registry``, a new ``Registry`` by default, with ``*_params``) or as
    instances. Raises ``RecordingError`` naming the recording when it has no hand, no contact or no tag.
    """
    rec = recording if isinstance(recording, Recording) else open_recording(recording)
    cfg = config or PriorExtractionConfig()
    reg = registry or Registry()
    hands: HandDetector = _create(reg, "hand_detectors", hand_detector, hand_params)
    objects: ObjectDetector = _create(reg, "object_detectors", object_detector, object_params)
    squeeze: Compressor = _create(reg, "compressors", compressor, compressor_params)
    n = len(rec)
    times = np.asarray(rec.times_s, dtype=np.float64)

    tr = _measure(rec, hands, objects, cfg)
    hand_missing = ~np.all(np.isfinite(tr.hand_box), axis=1)
    if hand_missing.all():
        raise RecordingError(f"no hand found by {type(hands).__name__} in any of the {n} frames", path=rec.path)
    hand_no_depth = ~hand_missing & ~np.all(np.isfinite(tr.wrist_m), axis=1)
    no_wrist = hand_missing | hand_no_depth
    if no_wrist.all():
        raise RecordingError(f"no depth at the wrist in any of the {n} frames with a hand", path=rec.path)

    contact = np.zeros(n, dtype=bool)
    intervals: list[ContactInterval] = []
    for name, o in sorted(tr.objects.items()):
        for first, last in contact_from_gaps(
            times,
            o["gap"],
            o["point"],
            tr.wrist_m,
            cfg,
            pixels_px=o["pixel"] if cfg.contact_timing == "motion" else None,
        ):
            contact[first : last + 1] = True
            intervals.append(ContactInterval(first=first, last=last, name=name))
    if not contact.any():
        raise RecordingError(
            f"no contact: the hand never came within {cfg.near_on_m} m of an object that then moved by "
            f"{cfg.moved_m} m ({len(tr.objects)} object names seen: {', '.join(sorted(tr.objects)) or 'none'})",
            path=rec.path,
        )
    intervals.sort(key=lambda c: (c.first, c.name))

    counts, scores, n_tag_frames = _count_tags(rec, tr.hand_box, contact, objects, cfg)
    if not counts:
        raise RecordingError(
            f"no object found by {type(objects).__name__} in the anchor boxes around the hand in the "
            f"{n_tag_frames} contact frames",
            path=rec.path,
        )
    tag = min(counts, key=lambda k: (-counts[k], -scores[k], k))
    tagged = tr.objects.get(tag)
    if tagged is None:
        raise RecordingError(f"the tag {tag!r} was found near the hand but never in a whole frame", path=rec.path)
    occluded = ~np.all(np.isfinite(tagged["pixel"]), axis=1)
    no_depth = ~occluded & ~np.all(np.isfinite(tagged["point"]), axis=1)
    if (occluded | no_depth).all():
        raise RecordingError(f"the tag {tag!r} has no depth in any frame it was seen in", path=rec.path)

    wrist_m = interpolate_missing(times, tr.wrist_m, no_wrist)
    wrist_px = interpolate_missing(times, tr.wrist_px, hand_missing)
    pixels = interpolate_missing(times, tagged["pixel"], occluded)
    points = interpolate_missing(times, tagged["point"], occluded | no_depth)
    hand = Trajectory(times_s=times, positions_m=wrist_m, contact=contact, gripper=contact.astype(np.float64))
    prior = Prior(hand=hand, obj=ObjectTrack(tag=tag, times_s=times, positions_m=points, pixels=pixels))
    kept = np.asarray(squeeze.compress(hand), dtype=np.int64)
    if kept.ndim != 1 or kept.size == 0 or kept[0] != 0 or np.any(np.diff(kept) <= 0) or kept[-1] >= n:
        raise ShapeError(
            f"compressor {type(squeeze).__name__} returned invalid indices {kept.tolist()}: "
            f"expected strictly increasing indices in [0, {n}) starting at 0"
        )
    return PriorExtraction(
        recording=rec.path,
        camera=rec.camera,
        config=cfg,
        prior=prior,
        kept=kept,
        waypoints=prior.take(kept),
        hand_boxes_px=tr.hand_box,
        wrist_px=wrist_px,
        object_boxes_px=tagged["box"],
        hand_missing=hand_missing,
        hand_no_depth=hand_no_depth,
        object_occluded=occluded,
        object_no_depth=no_depth,
        tag_counts=counts,
        contacts=tuple(intervals),
        n_tag_frames=n_tag_frames,
    )
