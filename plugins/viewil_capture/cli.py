"""``viewil recording``, ``viewil calibrate`` and ``viewil palette``: the ``viewil.commands`` entry points of
``viewil_capture`` (each an ``add_parser(subparsers)`` function; their libraries are imported when they run).

- ``recording import tum SRC --out DIR (--intrinsics FILE | --fx --fy --cx --cy) [--extrinsics FILE]``
- ``recording import realsense SRC.db3|.bag --out DIR [--extrinsics FILE] [--hole-filling 0|1|2|none]``
- ``recording show DIR [--out OUT.mp4|OUT.png] [--frames ...] [--hand-detector ...] [--object-detector ...]``
- ``calibrate DIR (--board-pose FILE | --tcp-poses FILE) [--board SX,SY,SQ,MK[,DICT]] [--frames ...] [--also DIR]``
- ``palette pick DIR --frame I --object NAME (--mask MASK.png | --points U,V ... | --click) --palette FILE.json``
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from view_core.cli_args import plugin_params
from view_core.errors import ConfigError

__all__ = ["add_recording_parser", "add_calibrate_parser", "add_palette_parser"]


def _frames_arg(text: str) -> list[int]:
    """``"0,3,5-8"`` -> [0, 3, 5, 6, 7, 8]."""
    out: list[int] = []
    try:
        for part in text.split(","):
            a, _, b = part.strip().partition("-")
            out.extend(range(int(a), int(b) + 1) if b else [int(a)])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected frame indices like 0,3,5-8, got {text!r}") from None
    if not out or min(out) < 0:
        raise argparse.ArgumentTypeError(f"expected frame indices >= 0, got {text!r}")
    return out


def _point_arg(text: str) -> tuple[float, float]:
    try:
        u, v = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a pixel U,V, got {text!r}") from None
    return u, v


def _triple_arg(text: str) -> tuple[int, int, int]:
    try:
        h, s, v = (int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected H,S,V integers, got {text!r}") from None
    return h, s, v


def _show_warnings(caught: list[warnings.WarningMessage]) -> None:
    for w in caught:
        sys.stderr.write(f"viewil: warning: {w.message}\n")


# recording import / show -------------------------------------------------------------------------------------------
def _cmd_import(args: argparse.Namespace) -> int:
    from viewil_capture.common import load_transform

    extrinsics = load_transform(args.extrinsics, "base_from_camera") if args.extrinsics else None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if args.source == "tum":
            from viewil_capture.tum import Intrinsics, import_tum

            flags = (args.fx, args.fy, args.cx, args.cy)
            if args.intrinsics is not None and any(v is not None for v in flags):
                args.parser.error("give --intrinsics FILE or --fx --fy --cx --cy, not both")
            if args.intrinsics is not None:
                intrinsics = Intrinsics.load(args.intrinsics)
            elif all(v is not None for v in flags):
                intrinsics = Intrinsics(fx=args.fx, fy=args.fy, cx=args.cx, cy=args.cy)
            else:
                args.parser.error(
                    "TUM folders carry no intrinsics: give --intrinsics FILE or all of --fx --fy --cx --cy"
                )
            summary = import_tum(
                args.src,
                args.out,
                intrinsics=intrinsics,
                base_from_camera=extrinsics,
                associations=args.associations,
                max_dt_s=args.max_dt_s,
                depth_factor=args.depth_factor,
            )
        else:
            from viewil_capture.realsense import import_realsense

            hole = None if args.hole_filling == "none" else int(args.hole_filling)
            summary = import_realsense(args.src, args.out, base_from_camera=extrinsics, hole_filling=hole)
    _show_warnings(caught)
    sys.stdout.write(
        f"recording {summary.path}: {summary.n_frames} frames, {summary.width_px} x {summary.height_px}"
        + (f"; left out: {'; '.join(summary.notes)}" if summary.notes else "")
        + "\n"
    )
    if args.json:
        sys.stdout.write(json.dumps(summary.as_dict(), sort_keys=True) + "\n")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from view_core.recording import open_recording
    from viewil_capture.show import FrameDetections, frame_detections, make_detectors, write_show_pngs, write_show_video

    hand, objects = make_detectors(
        hand_detector=args.hand_detector,
        object_detector=args.object_detector,
        hand_params=plugin_params("--hand-detector-params", args.hand_detector_params),
        object_params=plugin_params("--object-detector-params", args.object_detector_params),
    )

    def line(det: FrameDetections) -> None:
        if args.json:
            sys.stdout.write(json.dumps(det.as_dict(), sort_keys=True) + "\n")
            return
        hand_text = "no hand"
        if det.hand is not None:
            u, v = det.hand.wrist_px
            hand_text = f"hand wrist ({u:6.1f}, {v:6.1f}) score {det.hand.score:.2f}"
        objs = ", ".join(
            f"{o.tag} ({o.centroid_px[0]:.1f}, {o.centroid_px[1]:.1f}) {o.score:.2f}"
            if o.centroid_px is not None
            else f"{o.tag} {o.score:.2f}"
            for o in det.objects
        )
        sys.stdout.write(f"{det.index:6d} {det.time_s:8.3f}  {hand_text}  objects: {objs or 'none'}\n")

    if args.out is None:
        for det in frame_detections(open_recording(args.dir), hand, objects, frames=args.frames):
            line(det)
        return 0
    out = Path(args.out)
    if out.suffix.lower() == ".png":
        frames = args.frames if args.frames is not None else list(range(len(open_recording(args.dir))))
        written = write_show_pngs(args.dir, out, hand, objects, frames=frames, on_frame=line)
        sys.stdout.write(f"wrote {len(written)} PNG(s): {written[0]}{' ...' if len(written) > 1 else ''}\n")
    else:
        n = write_show_video(args.dir, out, hand, objects, frames=args.frames, on_frame=line)
        sys.stdout.write(f"wrote {out} ({n} frames)\n")
    return 0


def add_recording_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``recording import {tum,realsense}`` and ``recording show`` to ``viewil``'s subcommands."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "recording", help="import real RGB-D recordings (TUM folders, RealSense files) and show their detections"
    )
    rsub = parser.add_subparsers(dest="recording_command", required=True)
    imp = rsub.add_parser("import", help="convert a recording into the viewil-rgbd format")
    isub = imp.add_subparsers(dest="source", required=True)
    tum = isub.add_parser("tum", help="a folder in the TUM RGB-D convention (rgb/, depth/, rgb.txt, depth.txt)")
    rsense = isub.add_parser("realsense", help="an Intel RealSense recording (.db3; .bag) via pyrealsense2")
    for p in (tum, rsense):
        p.add_argument("src", metavar="SRC", help="the source folder (tum) or file (realsense)")
        p.add_argument("--out", required=True, metavar="DIR", help="the new recording's folder (absent or empty)")
        p.add_argument(
            "--extrinsics",
            metavar="JSON",
            help='the camera-to-base transform: {"base_from_camera": 4 x 4} (default: identity, with a warning)',
        )
        p.add_argument("--json", action="store_true", help="end with one JSON line of the import's summary")
        p.set_defaults(func=_cmd_import, parser=p)
    tum.add_argument(
        "--intrinsics", metavar="JSON", help='{"fx", "fy", "cx", "cy"} in pixels, OpenCV convention (as TUM lists them)'
    )
    for name in ("fx", "fy", "cx", "cy"):
        tum.add_argument(f"--{name}", type=float, default=None, help=f"{name} in pixels (instead of --intrinsics)")
    tum.add_argument(
        "--associations", metavar="FILE", help="pairs from associate.py: t_rgb rgb_file t_depth depth_file"
    )
    tum.add_argument("--max-dt-s", type=float, default=0.02, help="largest colour-depth time gap of a pair (0.02 s)")
    tum.add_argument("--depth-factor", type=float, default=5000.0, help="depth PNG units per metre (TUM: 5000)")
    rsense.add_argument(
        "--hole-filling",
        choices=["0", "1", "2", "none"],
        default="1",
        help="librealsense hole filling on the aligned depth: 0 from the left, 1 farthest around (default), "
        "2 nearest around, none",
    )
    show = rsub.add_parser(
        "show",
        help="a recording's frames with the hand and object detections drawn (to tune a palette or a glove)",
        description="Run the detectors on each frame and print what they find; with --out, draw it on the frames.",
    )
    show.add_argument("dir", metavar="DIR", help="the recording folder")
    show.add_argument("--out", metavar="OUT", help="a video (.mp4, .mkv, .avi, .mov) or PNG(s) (.png) to write")
    show.add_argument("--frames", type=_frames_arg, default=None, help="frames to show, e.g. 0,10,20-25 (all)")
    show.add_argument("--hand-detector", default="marker", help="hand detector plugin (marker)")
    show.add_argument("--hand-detector-params", metavar="JSON", help="its parameters, a JSON object")
    show.add_argument("--object-detector", default="color", help="object detector plugin (color)")
    show.add_argument(
        "--object-detector-params", metavar="JSON", help='its parameters, e.g. \'{"palette_path": "palette.json"}\''
    )
    show.add_argument("--json", action="store_true", help="one JSON line per frame instead of the text lines")
    show.set_defaults(func=_cmd_show)
    return parser


# calibrate ---------------------------------------------------------------------------------------------------------
def _tcp_poses(path: str) -> dict[int, np.ndarray]:
    from viewil_capture.common import check_rigid

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read TCP poses: {exc}", source=path) from exc
    poses = data.get("base_from_gripper") if isinstance(data, dict) else None
    if not isinstance(poses, dict) or not poses:
        raise ConfigError(f'{path}: expected {{"base_from_gripper": {{"FRAME": 4 x 4, ...}}}}', source=path)
    out = {}
    for key, T in poses.items():
        if not str(key).isdigit():
            raise ConfigError(f"{path}: base_from_gripper key {key!r} is not a frame index", source=path)
        out[int(key)] = check_rigid(T, where=f"{path}: base_from_gripper[{key}]", source=path)
    return out


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from viewil_capture.calibrate import BoardSpec, calibrate_recording, write_extrinsics
    from viewil_capture.common import load_transform

    spec = BoardSpec.parse(args.board)
    board = load_transform(args.board_pose, "base_from_board") if args.board_pose else None
    tcps = _tcp_poses(args.tcp_poses) if args.tcp_poses else None
    cal = calibrate_recording(args.dir, spec, frames=args.frames, base_from_board=board, base_from_gripper=tcps)
    summary = cal.summary()
    t = cal.base_from_camera[:3, 3]
    sys.stdout.write(
        f"{cal.method}: {len(cal.frames)} frames, {cal.n_corners} corners, reprojection RMS {cal.rms_px:.3f} px "
        f"(worst frame {float(np.max(cal.per_frame_rms_px)):.3f} px)\n"
        f"camera position in the base frame: ({t[0]:.4f}, {t[1]:.4f}, {t[2]:.4f}) m\n"
    )
    if not args.dry_run:
        for target in [args.dir, *args.also]:
            backup = write_extrinsics(target, cal.base_from_camera, calibration={**summary, "source": str(args.dir)})
            sys.stdout.write(f"wrote base_from_camera into {Path(target) / 'recording.json'} (backup: {backup.name})\n")
    if args.json:
        sys.stdout.write(json.dumps(summary, sort_keys=True) + "\n")
    return 0


def add_calibrate_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``calibrate`` (ChArUco camera-to-base extrinsics) to ``viewil``'s subcommands."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "calibrate",
        help="camera-to-base extrinsics from a ChArUco board in a recording, written into its recording.json",
        description="Find a ChArUco board in the recording's frames and solve for the camera's pose in the robot "
        "base frame: from a still board at a known pose (--board-pose), or from a board held by the gripper at "
        "known TCP poses (--tcp-poses, hand-eye). Prints the reprojection error; writes base_from_camera into the "
        "recording (and --also others from the same camera), keeping a backup of each recording.json.",
    )
    parser.add_argument("dir", metavar="DIR", help="the recording that shows the board (its intrinsics are used)")
    how = parser.add_mutually_exclusive_group(required=True)
    how.add_argument("--board-pose", metavar="JSON", help='the still board\'s pose: {"base_from_board": 4 x 4}')
    how.add_argument(
        "--tcp-poses", metavar="JSON", help='the gripper\'s pose per frame: {"base_from_gripper": {"FRAME": 4 x 4}}'
    )
    parser.add_argument(
        "--board",
        default="5,7,0.04,0.03,DICT_5X5_100",
        help="SX,SY,SQUARE_M,MARKER_M[,DICT] (5,7,0.04,0.03,DICT_5X5_100)",
    )
    parser.add_argument("--frames", type=_frames_arg, default=None, help="frames to use (all; with --tcp-poses: its)")
    parser.add_argument("--also", nargs="*", default=[], metavar="DIR", help="more recordings from the same camera")
    parser.add_argument("--dry-run", action="store_true", help="print the result, write nothing")
    parser.add_argument("--json", action="store_true", help="end with one JSON line of the calibration")
    parser.set_defaults(func=_cmd_calibrate)
    return parser


# palette pick ------------------------------------------------------------------------------------------------------
def _cmd_pick(args: argparse.Namespace) -> int:
    from view_core.recording import open_recording
    from viewil_capture.palette_pick import merge_palette, pick_hsv, picked_pixels

    rec = open_recording(args.dir)
    if not 0 <= args.frame < len(rec):
        args.parser.error(f"--frame {args.frame}: the recording has frames 0-{len(rec) - 1}")
    rgb = rec.color(args.frame)
    mask = None
    if args.mask is not None:
        import cv2

        mask = cv2.imread(args.mask, cv2.IMREAD_UNCHANGED)
        if mask is None:
            raise ConfigError(f"--mask {args.mask}: not an image", key="mask")
    if args.click:
        from viewil_capture.palette_click import ClickPicker, pick_by_clicking

        picker = ClickPicker(
            rgb=rgb,
            name=args.object,
            palette_path=args.palette,
            append=args.append,
            radius_px=args.radius_px,
            margin=args.margin,
            trim=args.trim,
        )
        picked = pick_by_clicking(picker)
        if picked is None:
            sys.stdout.write(f"{args.object}: cancelled; {args.palette} is unchanged\n")
            return 1
        hsv, source = picked, f"{len(picker.points)} clicked points"
    else:
        pixels = picked_pixels(rgb, mask=mask, points=args.points, radius_px=args.radius_px)
        hsv, source = pick_hsv(pixels, margin=args.margin, trim=args.trim), f"{pixels.shape[0]} pixels"
    merge_palette(args.palette, args.object, hsv, append=args.append)
    sys.stdout.write(f"{args.object}: hsv {list(hsv)} from {source} -> {args.palette}\n")
    return 0


def add_palette_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``palette pick`` (HSV ranges from a mask, points or clicks) to ``viewil``'s subcommands."""
    parser: argparse.ArgumentParser = subparsers.add_parser("palette", help="make palette files for the color detector")
    psub = parser.add_subparsers(dest="palette_command", required=True)
    pick = psub.add_parser(
        "pick",
        help="an object's HSV range from picked pixels of a frame, merged into a palette file",
        description="Pick an object's pixels in one frame (a mask PNG, or points with a square around each), "
        "take their HSV range with a margin, and set it as the object's range in the palette (created if absent). "
        "The merged palette is checked by the color detector (no overlaps) before it is written. With --click the "
        "points are clicked in a window that previews what the detector finds with the range so far.",
    )
    pick.add_argument("dir", metavar="DIR", help="the recording folder")
    pick.add_argument("--frame", type=int, required=True, help="the frame index")
    pick.add_argument("--object", required=True, metavar="NAME", help="the object's palette name (e.g. cup)")
    where = pick.add_mutually_exclusive_group(required=True)
    where.add_argument("--mask", metavar="MASK.png", help="a PNG the frame's size, non-zero on the object")
    where.add_argument("--points", type=_point_arg, nargs="+", metavar="U,V", help="pixels on the object")
    where.add_argument(
        "--click",
        action="store_true",
        help="click on the object in a window, with a live preview of the color detector's detections (needs a "
        "display); enter saves, escape cancels",
    )
    pick.add_argument("--radius-px", type=int, default=2, help="--points: the square's half-size (2: 5 x 5)")
    pick.add_argument("--palette", required=True, metavar="FILE.json", help="the palette to write or merge into")
    pick.add_argument("--margin", type=_triple_arg, default=(4, 40, 40), help="widening H,S,V (4,40,40)")
    pick.add_argument("--trim", type=float, default=0.01, help="fraction dropped at each end per channel (0.01)")
    pick.add_argument("--append", action="store_true", help="add the range to the object's ranges, not replace them")
    pick.set_defaults(func=_cmd_pick, parser=pick)
    return parser
