"""``viewil prior extract DIR``: the prior of an RGB-D recording (``view_core.prior_extract``), printed, as JSON, or
drawn on the video.

``add_parser(sub)`` adds the ``prior`` command to the main parser's subparsers. ``--overlay OUT.mp4`` writes the
recording's colour frames with the hand box, the anchor boxes (contact frames), the tagged object's box and track
and the compressed waypoints drawn on them, encoded with PyAV (``pip install 'viewil[vision]'``), drawn with OpenCV;
both are imported only when an overlay is asked for. ``--hand-detector-params JSON`` passes the hand detector's
parameters (a JSON object, e.g. the ``mediapipe`` detector's ``model_path``), validated through the registry before
the recording is read.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from view_core.cli_args import plugin_params
from view_core.prior_extract import PriorExtraction, anchor_boxes
from view_core.video_file import frame_rate, write_video

__all__ = ["add_parser", "write_overlay"]

#: overlay colours, RGB
HAND_RGB = (40, 220, 60)
ANCHOR_RGB = (0, 200, 220)
OBJECT_RGB = (255, 40, 40)
WAYPOINT_RGB = (255, 255, 255)
CONTACT_RGB = (255, 200, 0)


def _cv2() -> ModuleType:
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - opencv comes with the vision and all extras
        raise ImportError("opencv is needed to draw --overlay videos: pip install 'viewil[vision]'") from exc
    return cv2


def _ipt(p: np.ndarray) -> tuple[int, int]:
    return round(float(p[0])), round(float(p[1]))


def _draw(cv2: ModuleType, rgb: np.ndarray, res: PriorExtraction, i: int, wp_px: np.ndarray) -> np.ndarray:
    img = np.ascontiguousarray(rgb.copy())
    cam = res.camera
    cfg = res.config
    box = res.hand_boxes_px[i]
    contact = bool(res.prior.hand.contact[i])
    if np.all(np.isfinite(box)):
        if contact:
            for x0, y0, x1, y1 in anchor_boxes(
                box,
                scales=cfg.anchor_scales,
                aspects=cfg.anchor_aspects,
                width_px=cam.width_px,
                height_px=cam.height_px,
            ):
                cv2.rectangle(img, (int(x0), int(y0)), (int(x1) - 1, int(y1) - 1), ANCHOR_RGB, 1)
        cv2.rectangle(img, _ipt(box[:2]), _ipt(box[2:] - 1), HAND_RGB, 1)
    obox = res.object_boxes_px[i]
    if np.all(np.isfinite(obox)):
        cv2.rectangle(img, _ipt(obox[:2]), _ipt(obox[2:] - 1), OBJECT_RGB, 1)
    pixels = res.prior.obj.pixels
    if pixels is not None:
        track = np.round(pixels[: i + 1]).astype(np.int32)
        if track.shape[0] > 1:
            cv2.polylines(img, [track.reshape(-1, 1, 2)], False, OBJECT_RGB, 1)
        # a hollow marker where the object is occluded (interpolated), a filled one where it was seen
        cv2.circle(img, _ipt(pixels[i]), 2, OBJECT_RGB, 1 if res.object_occluded[i] else -1)
    finite = np.all(np.isfinite(wp_px), axis=1)
    pts = np.round(wp_px[finite]).astype(np.int32)
    if pts.shape[0] > 1:
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, WAYPOINT_RGB, 1)
    for p, c in zip(wp_px[finite], res.waypoints.hand.contact[finite], strict=True):
        cv2.circle(img, _ipt(p), 2, CONTACT_RGB if c else WAYPOINT_RGB, -1)
    label = f"{res.tag} {i}" + (" contact" if contact else "")
    cv2.putText(img, label, (2, 10), cv2.FONT_HERSHEY_SIMPLEX, 0.3, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def write_overlay(res: PriorExtraction, out: str | Path) -> int:
    """Write the recording's frames with the extraction drawn on them to ``out`` (its container chosen by the
    suffix: .mp4, .mkv, .avi, ...), at the recording's frame rate. Returns the number of frames written.
    """
    from view_core.recording import open_recording

    cv2 = _cv2()
    rec = open_recording(res.recording)
    cam = rec.camera
    wp_px = cam.project(res.waypoints.hand.positions_m)
    frames = (_draw(cv2, frame.rgb, res, frame.index, wp_px) for frame in rec)
    return write_video(
        out, frames, width_px=cam.width_px, height_px=cam.height_px, rate=frame_rate(rec.times_s), option="--overlay"
    )


def _fmt(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(x):7.3f}" for x in v) + ")"


def _print(res: PriorExtraction) -> None:
    w = sys.stdout.write
    counts = ", ".join(f"{k} {v}" for k, v in sorted(res.tag_counts.items(), key=lambda kv: (-kv[1], kv[0])))
    w(f"recording {res.recording}: {len(res)} frames\n")
    w(f"tag: {res.tag}  (anchor crops per name: {counts}; {res.n_tag_frames} contact frames)\n")
    for c in res.contacts:
        w(f"contact with {c.name}: frames {c.first}-{c.last}\n")
    hm, oc = int(res.hand_missing.sum()), int(res.object_occluded.sum())
    w(f"hand missing in {hm} frames, {res.tag} occluded in {oc} frames (interpolated, flagged)\n")
    hand = res.waypoints.hand
    w(f"waypoints ({len(hand)} of {len(res)} frames):\n")
    w("  frame     t_s  position_m (base frame)      contact\n")
    for k, t, p, c in zip(res.kept, hand.times_s, hand.positions_m, hand.contact, strict=True):
        w(f"  {int(k):5d} {float(t):7.3f}  {_fmt(p)}  {'yes' if c else 'no'}\n")
    obj = res.prior.obj
    pixels = obj.pixels if obj.pixels is not None else np.full((len(res), 2), np.nan)
    w(f"object track ({res.tag}):\n")
    w("  frame     t_s  pixel (u, v)        position_m (base frame)      \n")
    for i, (t, uv, p) in enumerate(zip(obj.times_s, pixels, obj.positions_m, strict=True)):
        flag = "  occluded" if res.object_occluded[i] else ("  no depth" if res.object_no_depth[i] else "")
        w(f"  {i:5d} {float(t):7.3f}  ({uv[0]:7.1f}, {uv[1]:7.1f})  {_fmt(p)}{flag}\n")


def _cmd_extract(args: argparse.Namespace) -> int:
    from view_core.prior_extract import extract_prior
    from view_core.registry import Registry

    registry = Registry()
    hand_params = plugin_params("--hand-detector-params", args.hand_detector_params)
    # checked before the recording is read, so a bad parameter fails at once, naming the plugin and the field
    registry.validate("hand_detectors", args.hand_detector, hand_params, where="--hand-detector-params")
    res = extract_prior(
        args.dir,
        hand_detector=args.hand_detector,
        object_detector=args.object_detector,
        compressor=args.compressor,
        hand_params=hand_params,
        registry=registry,
    )
    _print(res)
    if args.overlay is not None:
        n = write_overlay(res, args.overlay)
        sys.stdout.write(f"overlay: {args.overlay} ({n} frames)\n")
    if args.json:
        summary = res.summary()
        if args.overlay is not None:
            summary["overlay"] = str(args.overlay)
        sys.stdout.write(json.dumps(summary, sort_keys=True, allow_nan=False) + "\n")
    sys.stdout.flush()
    return 0


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``prior extract`` to ``sub`` (the main parser's ``add_subparsers()``); returns the ``prior`` parser."""
    prior = sub.add_parser("prior", help="extract a prior (hand waypoints, contact, tagged object) from a recording")
    psub = prior.add_subparsers(dest="prior_command", required=True)
    ext = psub.add_parser(
        "extract",
        help="the prior of one viewil-rgbd recording (paper Algorithm 2)",
        description="Detect the hand and objects in every frame of the recording in DIR, find the contact, tag the "
        "object handled most, track it, and compress the hand path to waypoints (robot base frame).",
    )
    ext.add_argument("dir", metavar="DIR", help="the recording folder (recording.json, color/, depth/)")
    ext.add_argument("--hand-detector", default="marker", help="hand detector plugin (default marker)")
    ext.add_argument(
        "--hand-detector-params",
        metavar="JSON",
        default=None,
        help='the hand detector\'s parameters as a JSON object, e.g. \'{"model_path": "hand_landmarker.task"}\' '
        "(viewil plugins list --json shows each plugin's)",
    )
    ext.add_argument("--object-detector", default="color", help="object detector plugin (default color)")
    ext.add_argument("--compressor", default="squishe", help="compressor plugin for the waypoints (default squishe)")
    ext.add_argument("--json", action="store_true", help="end with one JSON line: tag, waypoints, object_track")
    ext.add_argument("--overlay", metavar="OUT.mp4", default=None, help="write the video with the extraction drawn")
    ext.set_defaults(func=_cmd_extract)
    return prior
