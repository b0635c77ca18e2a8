"""Import an Intel RealSense recording (``.db3``, or ``.bag``) into a ``viewil-rgbd`` recording, via pyrealsense2.

pyrealsense2 (``pip install 'viewil[realsense]'``; on Linux it needs the system's ``libusb-1.0``, Debian's
``libusb-1.0-0``) is imported only here, when an import runs. librealsense 2.59 records ROS 2 ``.db3`` files
(its recorder refuses other names); older versions record ROS 1 ``.bag`` files. Both go through the same playback
device (``rs.config.enable_device_from_file``); which formats it reads is the installed build's to say, and a file
it cannot read is reported with its error.

Per frame, as the RealSense viewer and the SDK's examples do it:

1. Playback runs in non-real-time mode, set on the resolved device *before* the pipeline starts (set after, the
   first frames race past a slow consumer and are lost), so the importer's own pace (PNG encoding) decides the
   speed and no frame is skipped for being late.
2. The pipeline's syncer pairs depth and colour framesets; a set that lacks one of them (the syncer emits those
   while it learns the streams) is counted in ``dropped``, as are colour frame numbers that never arrive.
3. ``rs.align(rs.stream.color)``: depth re-projected into the colour camera (its intrinsics, the recorded
   depth-to-colour extrinsics), so one pixel of the output shows the same point in both images.
4. ``rs.hole_filling_filter`` on the *aligned* depth, offline (mode ``hole_filling``: 0 fill from the left,
   1 the farthest of the neighbours, the SDK's default, 2 the nearest; None: no filling). After alignment, so the
   holes it fills include the alignment's occlusion shadows, which the detectors would otherwise see as NaN.

The output's intrinsics are the colour stream's (``ppx + 0.5``: viewil puts pixel centres at +0.5, librealsense at
integers); a colour stream with lens distortion coefficients is stored as a pinhole with a ``CaptureWarning`` and
the coefficients in the provenance. Depth is written in the device's depth units (``depth_scale_m``: usually
1 mm), so the 16-bit values are kept exactly. Times are the colour frames' timestamps from the first one's.
"""

from __future__ import annotations

import itertools
import math
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from view_core.errors import ConfigError, RecordingError, ShapeError
from view_core.model import Camera
from view_core.recording import RecordingWriter
from viewil_capture.common import CaptureWarning, ImportSummary, identity_extrinsics

__all__ = ["realsense_module", "import_realsense", "color_to_rgb", "SUFFIXES", "COLOR_FORMATS"]

#: the recording files librealsense plays back: ROS 1 bags and ROS 2 (sqlite) bags
SUFFIXES = (".bag", ".db3")
#: colour stream formats the importer converts to RGB
COLOR_FORMATS = ("rgb8", "bgr8", "rgba8", "bgra8", "yuyv", "uyvy")
#: how long to wait for the next frameset before the playback counts as finished, ms
FRAME_TIMEOUT_MS = 2000
_POLL_MS = 100


def realsense_module() -> ModuleType:
    """pyrealsense2, imported on first use, with what to install when it is missing or cannot load."""
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        hint = "pyrealsense2 is needed to read RealSense recordings: pip install 'viewil[realsense]'"
        if "libusb" in str(exc):
            hint += " (and the system's libusb: apt-get install libusb-1.0-0)"
        raise ImportError(f"{hint}; {exc}") from exc
    return rs


def color_to_rgb(fmt: str, data: np.ndarray, *, width_px: int, height_px: int) -> np.ndarray:
    """A colour frame's buffer in librealsense format ``fmt`` (``COLOR_FORMATS``) -> (H, W, 3) uint8 RGB."""
    a = np.asarray(data, dtype=np.uint8)
    if fmt in ("yuyv", "uyvy"):
        import cv2

        code = cv2.COLOR_YUV2RGB_YUYV if fmt == "yuyv" else cv2.COLOR_YUV2RGB_UYVY
        return np.asarray(cv2.cvtColor(a.reshape(height_px, width_px, 2), code))
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}.get(fmt)
    if channels is None:
        raise ShapeError(f"colour format {fmt!r} is not supported; expected one of {', '.join(COLOR_FORMATS)}")
    if a.size != height_px * width_px * channels:
        raise ShapeError(f"colour frame: expected {width_px} x {height_px} x {channels} bytes for {fmt}, got {a.size}")
    a = a.reshape(height_px, width_px, channels)[:, :, :3]
    return np.ascontiguousarray(a[:, :, ::-1] if fmt.startswith("bgr") else a)


def _format_name(rs: ModuleType, fmt: Any) -> str:
    return str(fmt).rsplit(".", 1)[-1]


def _streams(rs: ModuleType, profile: Any, src: Path) -> tuple[Any, Any]:
    depth = color = None
    for s in profile.get_streams():
        if s.stream_type() == rs.stream.depth and s.format() == rs.format.z16 and depth is None:
            depth = s.as_video_stream_profile()
        elif s.stream_type() == rs.stream.color and color is None:
            color = s.as_video_stream_profile()
    missing = [name for name, s in (("depth (z16)", depth), ("colour", color)) if s is None]
    if missing:
        raise RecordingError(f"the recording has no {' and no '.join(missing)} stream", path=src)
    assert color is not None and depth is not None
    fmt = _format_name(rs, color.format())
    if fmt not in COLOR_FORMATS:
        raise RecordingError(f"colour stream format {fmt!r} is not one of {', '.join(COLOR_FORMATS)}", path=src)
    return depth, color


def import_realsense(
    src: str | Path,
    out: str | Path,
    *,
    base_from_camera: np.ndarray | None = None,
    hole_filling: int | None = 1,
    png_compression: int = 3,
    frame_timeout_ms: int = FRAME_TIMEOUT_MS,
) -> ImportSummary:
    """Convert the RealSense recording ``src`` into the recording folder ``out`` (module docstring), one frameset at
    a time. Errors name the file (and, once frames are read, the output frame).
    """
    src = Path(src)
    if src.suffix.lower() not in SUFFIXES:
        raise RecordingError(f"expected a RealSense recording ({' or '.join(SUFFIXES)}), got {src.suffix!r}", path=src)
    if not src.is_file():
        raise RecordingError("no such file", path=src)
    if hole_filling is not None and hole_filling not in (0, 1, 2):
        raise ConfigError(f"hole_filling: expected 0, 1, 2 or None, got {hole_filling!r}", key="hole_filling")
    rs = realsense_module()
    cfg = rs.config()
    pipe = rs.pipeline()
    try:
        cfg.enable_device_from_file(str(src), repeat_playback=False)
        resolved = cfg.resolve(rs.pipeline_wrapper(pipe))
        resolved.get_device().as_playback().set_real_time(False)
    except RuntimeError as exc:
        raise RecordingError(f"pyrealsense2 {rs.__version__} cannot play it back: {exc}", path=src) from exc
    depth_profile, color_profile = _streams(rs, resolved, src)
    intr = color_profile.get_intrinsics()
    coeffs = [float(c) for c in intr.coeffs]
    if any(c != 0.0 for c in coeffs):
        warnings.warn(
            f"{src}: the colour stream has lens distortion ({intr.model}, {coeffs}); it is stored as a pinhole "
            "(the recording format has no distortion), so points far from the centre are off by that much",
            CaptureWarning,
            stacklevel=2,
        )
    extrinsics = base_from_camera if base_from_camera is not None else identity_extrinsics(str(src))
    camera = Camera(
        width_px=int(intr.width),
        height_px=int(intr.height),
        fx_px=float(intr.fx),
        fy_px=float(intr.fy),
        cx_px=float(intr.ppx) + 0.5,
        cy_px=float(intr.ppy) + 0.5,
        world_from_camera=extrinsics,
    )
    fmt = _format_name(rs, color_profile.format())
    align = rs.align(rs.stream.color)
    hole = None
    if hole_filling is not None:
        hole = rs.hole_filling_filter()
        hole.set_option(rs.option.holes_fill, float(hole_filling))
    try:
        profile = pipe.start(cfg)
    except RuntimeError as exc:
        raise RecordingError(f"pyrealsense2 {rs.__version__} cannot start its playback: {exc}", path=src) from exc
    try:
        depth_scale_m = float(profile.get_device().first_depth_sensor().get_depth_scale())
        if not (math.isfinite(depth_scale_m) and depth_scale_m > 0):
            raise RecordingError(f"the depth sensor's depth scale is {depth_scale_m!r}", path=src)
        d2c = depth_profile.get_extrinsics_to(color_profile)
        provenance = {
            "importer": "viewil_capture.realsense",
            "source": str(src.resolve()),
            "pyrealsense2": rs.__version__,
            "align": "rs.align(rs.stream.color)",
            "hole_filling": hole_filling,
            "color_format": fmt,
            "color_distortion": {"model": str(intr.model), "coeffs": coeffs},
            "depth_to_color": {
                "rotation": [float(v) for v in d2c.rotation],
                "translation_m": [float(v) for v in d2c.translation],
            },
            "extrinsics": "given" if base_from_camera is not None else "identity (not calibrated)",
        }
        summary = _convert(
            rs,
            pipe,
            align,
            hole,
            fmt,
            camera,
            depth_scale_m,
            provenance,
            src,
            Path(out),
            png_compression,
            frame_timeout_ms,
        )
    finally:
        pipe.stop()
    if summary.dropped:
        warnings.warn(f"{src}: {'; '.join(summary.notes)}", CaptureWarning, stacklevel=2)
    return summary


def _convert(
    rs: ModuleType,
    pipe: Any,
    align: Any,
    hole: Any,
    fmt: str,
    camera: Camera,
    depth_scale_m: float,
    provenance: dict[str, Any],
    src: Path,
    out: Path,
    png_compression: int,
    frame_timeout_ms: int,
) -> ImportSummary:
    writer = RecordingWriter(
        path=out, camera=camera, depth_scale_m=depth_scale_m, provenance=provenance, png_compression=png_compression
    )
    incomplete = repeated = 0
    numbers: list[int] = []
    t0_ms: float | None = None
    last_ms = -math.inf
    playback = pipe.get_active_profile().get_device().as_playback()
    waited_ms = 0
    while True:
        ok, frames = pipe.try_wait_for_frames(_POLL_MS)
        if not ok:  # the end of the file, once the playback says it has stopped, or after frame_timeout_ms
            waited_ms += _POLL_MS
            stopped = playback.current_status() == rs.playback_status.stopped
            if (stopped and (len(writer) or incomplete)) or waited_ms >= frame_timeout_ms:
                break
            continue
        waited_ms = 0
        if not (frames.get_depth_frame() and frames.get_color_frame()):
            incomplete += 1
            continue
        aligned = align.process(frames)
        depth_frame, color_frame = aligned.get_depth_frame(), aligned.get_color_frame()
        if hole is not None:
            depth_frame = hole.process(depth_frame)
        t_ms = float(color_frame.get_timestamp())
        if t_ms <= last_ms:
            repeated += 1
            continue
        index = len(writer)
        units = np.asanyarray(depth_frame.get_data())
        if units.shape != (camera.height_px, camera.width_px):
            raise RecordingError(
                f"aligned depth is {units.shape[1]} x {units.shape[0]}, the colour stream "
                f"{camera.width_px} x {camera.height_px}",
                path=src,
                frame=index,
            )
        try:
            rgb = color_to_rgb(
                fmt, np.asanyarray(color_frame.get_data()), width_px=camera.width_px, height_px=camera.height_px
            )
        except ShapeError as exc:
            raise RecordingError(str(exc), path=src, frame=index) from None
        depth_m = units.astype(np.float64) * depth_scale_m
        depth_m[units == 0] = np.nan
        t0_ms = t_ms if t0_ms is None else t0_ms
        writer.write((t_ms - t0_ms) / 1000.0, rgb, depth_m)
        numbers.append(int(color_frame.get_frame_number()))
        last_ms = t_ms
        del aligned, depth_frame, color_frame, frames  # hand the frames back to librealsense's pool now
    if not len(writer):
        raise RecordingError("no frameset with both depth and colour was played back", path=src)
    gaps = int(sum(max(0, b - a - 1) for a, b in itertools.pairwise(numbers)))
    notes = []
    if incomplete:
        notes.append(f"{incomplete} framesets without both depth and colour")
    if repeated:
        notes.append(f"{repeated} framesets repeating an earlier colour timestamp")
    if gaps:
        notes.append(f"{gaps} colour frame numbers missing between the first and the last")
    writer.provenance = {
        **writer.provenance,
        "t0_ms": t0_ms,
        "dropped": {"incomplete": incomplete, "repeated": repeated, "missing_numbers": gaps},
    }
    writer.close()
    return ImportSummary(
        path=out,
        n_frames=len(writer),
        width_px=camera.width_px,
        height_px=camera.height_px,
        dropped=incomplete + repeated + gaps,
        notes=tuple(notes),
    )
