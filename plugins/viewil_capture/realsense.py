"""Import an Intel RealSense recording (``.db3``, or ``.bag``) into a ``viewil-rgbd`` recording, via pyrealsense2.

pyrealsense2 (``pip install 'viewil[realsense]'``; on Linux it needs the system's ``libusb-1.0``, Debian's
``libusb-1.0-0``) is imported only here, when an import runs. librealsense 2.59 records ROS 2 ``.db3`` files
(its recorder refuses other names); older versions record ROS 1 ``.bag`` files. Both are opened as a playback
device (``rs.context.load_device``); which formats it reads is the installed build's to say, and a file it cannot
read is reported with its error.

Per frame:

1. Sensor-level playback, not ``rs.pipeline``: the depth and colour sensors of the playback device are opened on
   their recorded streams and started with a callback. The pipeline never delivered the first frame pair of a
   ``.bag`` written by pyrealsense2 2.55.1 (9 of 10 frames, uncounted), where the sensors yield all of them. The
   playback is paused until every sensor has started (the reader starts with the first sensor started, and a
   stream's frames read before its own sensor starts are lost).
2. Non-real-time playback (``set_real_time(False)``, before the sensors start): the reader waits for the callback,
   and the callback waits while the importer's bounded queue is full, so the importer's own pace (PNG encoding)
   decides the speed and no frame is skipped for being late. librealsense silently drops a stream's frames while
   about 32 of them are held (measured on 2.59.1), so the importer holds a few at a time (``MAX_PENDING``).
3. Depth and colour are paired by timestamp (``FramePairer``): each colour frame takes the unused depth frame
   nearest in time, within ``max_dt_ms`` (by default half the colour stream's frame period). A colour frame with no
   depth that close is counted in ``dropped``, as are repeated colour timestamps and colour frame numbers that never
   arrive; depth frames no colour frame took are counted apart (a depth stream faster than the colour one leaves
   some by design).
4. ``rs.align(rs.stream.color)`` on a frameset composed of the pair (a ``processing_block``): depth re-projected
   into the colour camera (its intrinsics, the recorded depth-to-colour extrinsics), so one pixel of the output
   shows the same point in both images.
5. ``rs.hole_filling_filter`` on the *aligned* depth, offline (mode ``hole_filling``: 0 fill from the left,
   1 the farthest of the neighbours, the SDK's default, 2 the nearest; None: no filling). After alignment, so the
   holes it fills include the alignment's occlusion shadows, which the detectors would otherwise see as NaN.

The output's intrinsics are the colour stream's (``ppx + 0.5``: viewil puts pixel centres at +0.5, librealsense at
integers); a colour stream with lens distortion coefficients is stored as a pinhole with a ``CaptureWarning`` and
the coefficients in the provenance. Depth is written in the device's depth units (``depth_scale_m``: usually
1 mm), so the 16-bit values are kept exactly. Times are the colour frames' timestamps from the first one's.
"""

from __future__ import annotations

import contextlib
import math
import queue
import threading
import time
import warnings
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from view_core.errors import ConfigError, RecordingError, ShapeError
from view_core.model import Camera
from view_core.recording import RecordingWriter
from viewil_capture.common import CaptureWarning, ImportSummary, identity_extrinsics

__all__ = [
    "realsense_module",
    "import_realsense",
    "color_to_rgb",
    "FramePairer",
    "Pair",
    "SUFFIXES",
    "COLOR_FORMATS",
]

#: the recording files librealsense plays back: ROS 1 bags and ROS 2 (sqlite) bags
SUFFIXES = (".bag", ".db3")
#: colour stream formats the importer converts to RGB
COLOR_FORMATS = ("rgb8", "bgr8", "rgba8", "bgra8", "yuyv", "uyvy")
#: how long to wait for the next frame before the playback counts as finished, ms
FRAME_TIMEOUT_MS = 2000
#: frames of one stream the importer holds while pairing (librealsense drops frames once ~32 of a stream are held)
MAX_PENDING = 8
_QUEUE_FRAMES = 4
_POLL_S = 0.1
#: polls with an empty queue, once the playback has stopped, before the end is taken as reached
_QUIET_POLLS = 2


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


def _version(rs: ModuleType) -> str:
    return str(getattr(rs, "__version__", "(version unknown)"))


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


def _format_name(fmt: Any) -> str:
    return str(fmt).rsplit(".", 1)[-1]


@dataclass(frozen=True)
class Pair:
    """A colour frame and the depth frame paired with it (None: no depth frame within the tolerance)."""

    t_ms: float
    color: Any
    depth: Any | None


class FramePairer:
    """Pairs each colour frame with the unused depth frame nearest in time, within ``max_dt_ms``.

    Each stream arrives in its own time order (frames of the two streams interleave in any order). A colour frame is
    decided once a depth frame at or after its time has arrived (no later one can be nearer), or once ``max_pending``
    colour frames wait (the depth stream stalled), or at ``finish``. At most ``max_pending`` frames of each stream
    are held; depth frames no colour frame can take any more are let go and counted in ``unpaired_depth``.
    """

    def __init__(self, max_dt_ms: float, *, max_pending: int = MAX_PENDING) -> None:
        if not (math.isfinite(max_dt_ms) and max_dt_ms >= 0):
            raise ConfigError(f"max_dt_ms: expected a finite number >= 0, got {max_dt_ms!r}", key="max_dt_ms")
        if max_pending < 1:
            raise ConfigError(f"max_pending: expected at least 1, got {max_pending!r}", key="max_pending")
        self.max_dt_ms = float(max_dt_ms)
        self.max_pending = int(max_pending)
        self.unpaired_depth = 0
        self._depths: deque[tuple[float, Any]] = deque()
        self._colors: deque[tuple[float, Any]] = deque()
        self._last_color_ms = -math.inf

    def add_depth(self, t_ms: float, frame: Any) -> list[Pair]:
        """Take a depth frame; returns the colour frames this decides."""
        if self._depths and t_ms <= self._depths[-1][0]:
            self.unpaired_depth += 1  # a repeated (or backwards) depth timestamp: the earlier frame stays
            return []
        if t_ms < self._last_color_ms - self.max_dt_ms and not self._colors:
            self.unpaired_depth += 1  # every colour frame that could take it has been decided
            return []
        self._depths.append((t_ms, frame))
        out = self._decide(final=False)
        while len(self._depths) > self.max_pending:
            self._depths.popleft()
            self.unpaired_depth += 1
        return out

    def add_color(self, t_ms: float, frame: Any) -> list[Pair]:
        """Take a colour frame (times strictly increasing: the caller drops repeats); returns what this decides."""
        self._colors.append((t_ms, frame))
        self._last_color_ms = t_ms
        return self._decide(final=False)

    def finish(self) -> list[Pair]:
        """The end of both streams: decide every waiting colour frame, let go of the depth frames left."""
        out = self._decide(final=True)
        self.unpaired_depth += len(self._depths)
        self._depths.clear()
        return out

    def _decide(self, *, final: bool) -> list[Pair]:
        out = []
        while self._colors:
            t_c, color = self._colors[0]
            seen_after = bool(self._depths) and self._depths[-1][0] >= t_c
            if not (final or seen_after or len(self._colors) > self.max_pending):
                break
            self._colors.popleft()
            best = min(range(len(self._depths)), key=lambda k: abs(self._depths[k][0] - t_c), default=None)
            if best is not None and abs(self._depths[best][0] - t_c) <= self.max_dt_ms:
                for _ in range(best):  # older depth frames: a later colour frame is farther from them still
                    self._depths.popleft()
                    self.unpaired_depth += 1
                out.append(Pair(t_c, color, self._depths.popleft()[1]))
            else:
                while self._depths and self._depths[0][0] < t_c - self.max_dt_ms:
                    self._depths.popleft()
                    self.unpaired_depth += 1
                out.append(Pair(t_c, color, None))
        return out


class _SensorPlayback:
    """The recording's depth and colour sensors, opened on the chosen streams and started with a callback that hands
    each frame over through a bounded queue (module docstring, steps 1-2). ``frames()`` yields them in arrival
    order until the playback ends; ``close()`` stops the sensors (safe to call twice).
    """

    def __init__(self, rs: ModuleType, playback: Any, opened: list[tuple[Any, list[Any]]], timeout_ms: int) -> None:
        self._rs, self._playback, self._timeout_ms = rs, playback, timeout_ms
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=_QUEUE_FRAMES)
        self._closing = threading.Event()
        self._started: list[Any] = []
        self._opened: list[Any] = []
        try:
            # the reader starts with the first sensor started, and a stream's frames read before its sensor starts
            # are lost (1-4 of the first colour frames in 10 of 90 imports): paused until all of them run
            playback.pause()
            for sensor, profiles in opened:
                sensor.open(profiles)
                self._opened.append(sensor)
            for sensor, _ in opened:
                sensor.start(self._on_frame)
                self._started.append(sensor)
            playback.resume()
        except BaseException:
            self.close()
            raise

    def _on_frame(self, frame: Any) -> None:
        # librealsense's thread: block (the non-real-time reader waits) until the importer takes it, or it closes
        while not self._closing.is_set():
            try:
                self._queue.put(frame, timeout=_POLL_S)
                return
            except queue.Full:
                continue

    def frames(self) -> Iterator[Any]:
        got = quiet = 0
        last = time.monotonic()
        while True:
            try:
                frame = self._queue.get(timeout=_POLL_S)
            except queue.Empty:
                stopped = self._playback.current_status() == self._rs.playback_status.stopped
                quiet = quiet + 1 if stopped and got else 0
                if quiet >= _QUIET_POLLS or (time.monotonic() - last) * 1000 >= self._timeout_ms:
                    return
                continue
            got, quiet, last = got + 1, 0, time.monotonic()
            yield frame
            del frame

    def close(self) -> None:
        self._closing.set()
        while True:  # let go of what waits, so a callback blocked on the queue returns
            try:
                self._queue.get_nowait()
            except queue.Empty:
                break
        for sensor in self._started:
            with contextlib.suppress(RuntimeError):  # tearing down: a sensor already stopped
                sensor.stop()
        for sensor in self._opened:
            with contextlib.suppress(RuntimeError):  # tearing down: a sensor already stopped
                sensor.close()
        self._started, self._opened = [], []


class _Composer:
    """A depth and a colour frame as one frameset (what ``rs.align`` takes), through a processing block."""

    def __init__(self, rs: ModuleType) -> None:
        self._color: Any = None
        self._out = rs.frame_queue(2, keep_frames=True)
        self._block = rs.processing_block(self._compose)
        self._block.start(self._out)

    def _compose(self, depth: Any, source: Any) -> None:
        source.frame_ready(source.allocate_composite_frame([depth, self._color]))

    def __call__(self, depth: Any, color: Any) -> Any:
        self._color = color
        try:
            self._block.invoke(depth)
            return self._out.wait_for_frame().as_frameset()
        finally:
            self._color = None


def _streams(rs: ModuleType, device: Any, src: Path) -> tuple[Any, Any, list[tuple[Any, list[Any]]], Any]:
    """(depth profile, colour profile, [(sensor, its profiles to open)], the depth sensor)."""
    depth = color = None
    chosen: dict[int, tuple[Any, list[Any]]] = {}
    depth_sensor = None
    for k, sensor in enumerate(device.query_sensors()):
        for p in sensor.get_stream_profiles():
            if p.stream_type() == rs.stream.depth and p.format() == rs.format.z16 and depth is None:
                depth, depth_sensor = p.as_video_stream_profile(), sensor
            elif p.stream_type() == rs.stream.color and color is None:
                color = p.as_video_stream_profile()
            else:
                continue
            chosen.setdefault(k, (sensor, []))[1].append(p)
    missing = [name for name, s in (("depth (z16)", depth), ("colour", color)) if s is None]
    if missing:
        raise RecordingError(f"the recording has no {' and no '.join(missing)} stream", path=src)
    assert color is not None and depth is not None
    fmt = _format_name(color.format())
    if fmt not in COLOR_FORMATS:
        raise RecordingError(f"colour stream format {fmt!r} is not one of {', '.join(COLOR_FORMATS)}", path=src)
    return depth, color, list(chosen.values()), depth_sensor


def _depth_scale_m(depth_sensor: Any, src: Path) -> float:
    try:
        scale = float(depth_sensor.as_depth_sensor().get_depth_scale())
    except RuntimeError as exc:
        raise RecordingError(f"the depth stream's sensor gives no depth scale: {exc}", path=src) from exc
    if not (math.isfinite(scale) and scale > 0):
        raise RecordingError(f"the depth sensor's depth scale is {scale!r}", path=src)
    return scale


def import_realsense(
    src: str | Path,
    out: str | Path,
    *,
    base_from_camera: np.ndarray | None = None,
    hole_filling: int | None = 1,
    png_compression: int = 3,
    frame_timeout_ms: int = FRAME_TIMEOUT_MS,
    max_dt_ms: float | None = None,
) -> ImportSummary:
    """Convert the RealSense recording ``src`` into the recording folder ``out`` (module docstring), one frame pair
    at a time. ``max_dt_ms``: the most a depth frame's time may differ from its colour frame's (None: half the
    colour stream's frame period). Errors name the file (and, once frames are read, the output frame).
    """
    src = Path(src)
    if src.suffix.lower() not in SUFFIXES:
        raise RecordingError(f"expected a RealSense recording ({' or '.join(SUFFIXES)}), got {src.suffix!r}", path=src)
    if not src.is_file():
        raise RecordingError("no such file", path=src)
    if hole_filling is not None and hole_filling not in (0, 1, 2):
        raise ConfigError(f"hole_filling: expected 0, 1, 2 or None, got {hole_filling!r}", key="hole_filling")
    if max_dt_ms is not None and not (math.isfinite(max_dt_ms) and max_dt_ms >= 0):
        raise ConfigError(f"max_dt_ms: expected a finite number >= 0 or None, got {max_dt_ms!r}", key="max_dt_ms")
    rs = realsense_module()
    ctx = rs.context()
    try:
        device = ctx.load_device(str(src))
        playback = device.as_playback()
        playback.set_real_time(False)
    except RuntimeError as exc:
        raise RecordingError(f"pyrealsense2 {_version(rs)} cannot play it back: {exc}", path=src) from exc
    try:
        return _import(
            rs,
            device,
            playback,
            src,
            Path(out),
            base_from_camera=base_from_camera,
            hole_filling=hole_filling,
            png_compression=png_compression,
            frame_timeout_ms=frame_timeout_ms,
            max_dt_ms=max_dt_ms,
        )
    finally:
        with contextlib.suppress(RuntimeError):  # the device is already gone
            ctx.unload_device(str(src))


def _import(
    rs: ModuleType,
    device: Any,
    playback: Any,
    src: Path,
    out: Path,
    *,
    base_from_camera: np.ndarray | None,
    hole_filling: int | None,
    png_compression: int,
    frame_timeout_ms: int,
    max_dt_ms: float | None,
) -> ImportSummary:
    depth_profile, color_profile, opened, depth_sensor = _streams(rs, device, src)
    intr = color_profile.get_intrinsics()
    coeffs = [float(c) for c in intr.coeffs]
    if any(c != 0.0 for c in coeffs):
        warnings.warn(
            f"{src}: the colour stream has lens distortion ({intr.model}, {coeffs}); it is stored as a pinhole "
            "(the recording format has no distortion), so points far from the centre are off by that much",
            CaptureWarning,
            stacklevel=3,
        )
    fps = float(color_profile.fps())
    if max_dt_ms is None and not (math.isfinite(fps) and fps > 0):
        raise RecordingError(f"the colour stream's frame rate is {fps!r}: pass max_dt_ms to pair frames", path=src)
    tol_ms = float(max_dt_ms) if max_dt_ms is not None else 500.0 / fps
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
    depth_scale_m = _depth_scale_m(depth_sensor, src)
    fmt = _format_name(color_profile.format())
    d2c = depth_profile.get_extrinsics_to(color_profile)
    provenance = {
        "importer": "viewil_capture.realsense",
        "source": str(src.resolve()),
        "pyrealsense2": _version(rs),
        "playback": "sensor-level, not real time",
        "pairing": {"rule": "nearest depth timestamp, one-to-one", "max_dt_ms": tol_ms},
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
    hole = None
    if hole_filling is not None:
        hole = rs.hole_filling_filter()
        hole.set_option(rs.option.holes_fill, float(hole_filling))
    try:
        feed = _SensorPlayback(rs, playback, opened, frame_timeout_ms)
    except RuntimeError as exc:
        raise RecordingError(f"pyrealsense2 {_version(rs)} cannot start its playback: {exc}", path=src) from exc
    try:
        writer = RecordingWriter(
            path=out, camera=camera, depth_scale_m=depth_scale_m, provenance=provenance, png_compression=png_compression
        )
        summary = _Converter(rs, writer, fmt, camera, depth_scale_m, hole, src).run(feed, FramePairer(tol_ms))
    finally:
        feed.close()
    if summary.dropped:
        warnings.warn(f"{src}: {'; '.join(summary.notes)}", CaptureWarning, stacklevel=3)
    return summary


class _Converter:
    """Pairs, aligns, fills and writes the frames of one playback; keeps the counts of what it leaves out."""

    def __init__(
        self,
        rs: ModuleType,
        writer: RecordingWriter,
        fmt: str,
        camera: Camera,
        depth_scale_m: float,
        hole: Any,
        src: Path,
    ) -> None:
        self.rs, self.writer, self.fmt, self.camera, self.src = rs, writer, fmt, camera, src
        self.depth_scale_m, self.hole = depth_scale_m, hole
        self.align = rs.align(rs.stream.color)
        self.compose = _Composer(rs)
        self.no_depth = self.repeated = self.gaps = 0
        self.t0_ms: float | None = None
        self._domains: dict[str, str] = {}

    def run(self, feed: _SensorPlayback, pairer: FramePairer) -> ImportSummary:
        rs = self.rs
        last_ms = -math.inf
        last_number: int | None = None
        for frame in feed.frames():
            kind = frame.get_profile().stream_type()
            t_ms = float(frame.get_timestamp())
            if kind == rs.stream.depth:
                self._check_domain("depth", frame)
                pairs = pairer.add_depth(t_ms, frame)
            else:
                self._check_domain("colour", frame)
                if t_ms <= last_ms:
                    self.repeated += 1
                    continue
                number = int(frame.get_frame_number())
                if last_number is not None:
                    self.gaps += max(0, number - last_number - 1)
                last_ms, last_number = t_ms, number
                pairs = pairer.add_color(t_ms, frame)
            del frame
            for pair in pairs:
                self._write(pair)
        for pair in pairer.finish():
            self._write(pair)
        return self._summary(pairer)

    def _check_domain(self, stream: str, frame: Any) -> None:
        if stream in self._domains:
            return
        self._domains[stream] = _format_name(frame.get_frame_timestamp_domain())
        if len(set(self._domains.values())) > 1:
            raise RecordingError(
                f"depth timestamps are in the {self._domains['depth']} domain and colour ones in the "
                f"{self._domains['colour']} domain: they cannot be paired by time",
                path=self.src,
            )

    def _write(self, pair: Pair) -> None:
        if pair.depth is None:
            self.no_depth += 1
            return
        camera, index = self.camera, len(self.writer)
        aligned = self.align.process(self.compose(pair.depth, pair.color))
        depth_frame, color_frame = aligned.get_depth_frame(), aligned.get_color_frame()
        if self.hole is not None:
            depth_frame = self.hole.process(depth_frame)
        units = np.asanyarray(depth_frame.get_data())
        if units.shape != (camera.height_px, camera.width_px):
            raise RecordingError(
                f"aligned depth is {units.shape[1]} x {units.shape[0]}, the colour stream "
                f"{camera.width_px} x {camera.height_px}",
                path=self.src,
                frame=index,
            )
        try:
            rgb = color_to_rgb(
                self.fmt, np.asanyarray(color_frame.get_data()), width_px=camera.width_px, height_px=camera.height_px
            )
        except ShapeError as exc:
            raise RecordingError(str(exc), path=self.src, frame=index) from None
        depth_m = units.astype(np.float64) * self.depth_scale_m
        depth_m[units == 0] = np.nan
        self.t0_ms = pair.t_ms if self.t0_ms is None else self.t0_ms
        self.writer.write((pair.t_ms - self.t0_ms) / 1000.0, rgb, depth_m)
        del aligned, depth_frame, color_frame, units  # hand the frames back to librealsense's pools now

    def _summary(self, pairer: FramePairer) -> ImportSummary:
        writer = self.writer
        if not len(writer):
            raise RecordingError(
                "no colour frame with a depth frame close enough in time was played back", path=self.src
            )
        notes = []
        if self.no_depth:
            notes.append(f"{self.no_depth} colour frames with no depth frame within {pairer.max_dt_ms:g} ms")
        if self.repeated:
            notes.append(f"{self.repeated} colour frames repeating an earlier colour timestamp")
        if self.gaps:
            notes.append(f"{self.gaps} colour frame numbers missing between the first and the last")
        if pairer.unpaired_depth:
            notes.append(f"{pairer.unpaired_depth} depth frames paired with no colour frame (not counted as dropped)")
        writer.provenance = {
            **writer.provenance,
            "t0_ms": self.t0_ms,
            "dropped": {"no_depth": self.no_depth, "repeated": self.repeated, "missing_numbers": self.gaps},
            "unpaired_depth": pairer.unpaired_depth,
        }
        writer.close()
        return ImportSummary(
            path=writer.path,
            n_frames=len(writer),
            width_px=self.camera.width_px,
            height_px=self.camera.height_px,
            dropped=self.no_depth + self.repeated + self.gaps,
            notes=tuple(notes),
        )
