"""RealSense capture on the robot host: the ``ur-rtde`` backend's camera (``[camera]`` in the host's config).

pyrealsense2 (``pip install 'viewil[realsense]'``; on Linux it needs the system's libusb, Debian's ``libusb-1.0-0``)
is imported when the camera opens, not before. ``RealSenseCamera(settings)``:

- ``open()`` starts a pipeline on the device (``serial``, or the first one connected) with a colour (rgb8) and a
  depth (z16) stream, or on a recording (``playback``: played in real time, looped unless ``playback_repeat`` is
  off), drops ``warmup_frames`` framesets and starts one capture thread for the camera's life. ``camera`` is then
  the ``view_core`` Camera: the colour stream's intrinsics (``ppx + 0.5``: viewil puts pixel centres at +0.5,
  librealsense at integers) and the configured ``base_from_camera`` (what ``viewil calibrate`` wrote).
- The capture thread reads every frameset (so the one it hands out is never stale) and processes only those an
  execution needs, as ``viewil_capture``'s importer does: ``rs.align(rs.stream.color)`` (depth re-projected into
  the colour camera, so a pixel shows the same point in both images), then ``rs.hole_filling_filter`` on the
  aligned depth (its holes include the alignment's occlusion shadows), then depth in metres, float32, NaN where
  there is no reading: never 0 m, the rule of ``view_core.recording``.
- An execution calls ``begin(stop=, video=)``, ``request(row)`` as the arm arrives at a row whose view the plan asks
  for, and ``end()``. Each requested row gets the first frameset received after its request (its exposure precedes
  the request by at most the pipeline's latency, about one frame); with ``video``, the colour frames at
  ``video_hz`` from ``begin`` to ``end``. ``end`` waits at most ``frame_timeout_s`` for views still pending.
- A camera that delivers no frameset with both depth and colour for ``frame_timeout_s`` has failed (``failure``;
  the backend reports it as the fault "camera_failed"): during an execution the capture thread sets the execution's
  StopSignal (code "fault"), so the backend stops the arm (stopL) at its next poll. It recovers when framesets arrive
  again. Nothing here waits without a bound.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from view_core.model import Camera
from viewil_robot.backend import StopSignal
from viewil_robot.config import HOLE_FILLING, CameraSettings
from viewil_robot.errors import CameraError
from viewil_robot.wire import MAX_FRAME_BYTES

__all__ = ["RealSenseCamera", "View", "Capture", "realsense_module", "to_rgb", "INSTALL_HINT", "COLOR_FORMATS"]

log = logging.getLogger("viewil_robot.camera")
INSTALL_HINT = (
    "pyrealsense2 is needed for the host's RealSense camera: pip install 'viewil[realsense]' "
    "(on Debian / Ubuntu also the system's libusb: apt-get install libusb-1.0-0)"
)
#: colour formats a playback may hold (a device is always asked for rgb8)
COLOR_FORMATS = ("rgb8", "bgr8", "rgba8", "bgra8")
#: how long the capture thread waits for one frameset before it looks at its clock again, ms
POLL_MS = 50


def realsense_module() -> ModuleType:
    """pyrealsense2, imported on first use; CameraError with what to install when it is missing or cannot load."""
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        raise CameraError(f"{INSTALL_HINT} ({exc})", field="camera") from exc
    return rs


def to_rgb(fmt: str, data: np.ndarray, *, width_px: int, height_px: int) -> np.ndarray:
    """A colour frame's buffer in librealsense format ``fmt`` (``COLOR_FORMATS``) -> (H, W, 3) uint8 RGB, a copy."""
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}.get(fmt)
    if channels is None:
        raise CameraError(f"colour format {fmt!r} is not one of {', '.join(COLOR_FORMATS)}", field="camera")
    a = np.asarray(data, dtype=np.uint8)
    if a.size != height_px * width_px * channels:
        raise CameraError(
            f"a colour frame holds {a.size} bytes, {width_px} x {height_px} {fmt} is {height_px * width_px * channels}"
        )
    a = a.reshape(height_px, width_px, channels)[:, :, :3]
    return np.array(a[:, :, ::-1] if fmt.startswith("bgr") else a, dtype=np.uint8, order="C")


@dataclass(frozen=True, kw_only=True)
class View:
    """One processed frameset: rgb (H, W, 3) uint8; depth_m (H, W) float32 metres along the optical axis, aligned
    to the colour camera, NaN where there is no reading; received_s: the host's monotonic clock when it arrived;
    frame_number: the colour frame's number.
    """

    rgb: np.ndarray
    depth_m: np.ndarray
    received_s: float
    frame_number: int


@dataclass(kw_only=True)
class Capture:
    """What one execution gathered: ``views`` by plan row, ``delays_s`` by row (request to frameset, seconds),
    ``video`` the colour frames (F, H, W, 3) uint8 or None, ``video_truncated`` when it outgrew the wire's limit.
    """

    views: dict[int, View]
    delays_s: dict[int, float]
    video: np.ndarray | None
    video_truncated: bool = False


@dataclass(kw_only=True)
class _Session:
    stop: StopSignal
    video: bool
    next_video_s: float
    max_video_frames: int
    pending: dict[int, float] = field(default_factory=dict)
    views: dict[int, View] = field(default_factory=dict)
    delays_s: dict[int, float] = field(default_factory=dict)
    frames: list[np.ndarray] = field(default_factory=list)
    truncated: bool = False


class RealSenseCamera:
    """The host's RealSense camera (module docstring). Lifecycle: ``open()``, ``close()`` (safe twice)."""

    def __init__(self, settings: CameraSettings) -> None:
        self.settings = settings
        #: what the camera is, for messages: "RealSense 123456789012" or "playback /path/scene.db3"
        self.description = "RealSense (not open)"
        self.depth_scale_m = 0.0
        #: the colour stream's lens distortion (model, coefficients) when it has any: the views are not undistorted
        self.distortion: dict[str, Any] | None = None
        self._rs: ModuleType | None = None
        self._pipe: Any = None
        self._align: Any = None
        self._hole: Any = None
        self._format = "rgb8"
        self._camera: Camera | None = None
        self._thread: threading.Thread | None = None
        self._running = threading.Event()
        self._cond = threading.Condition()  # guards the fields below
        self._session: _Session | None = None
        self._failure: str | None = None
        self._last_frame_s = 0.0

    # lifecycle -------------------------------------------------------------------------------------------------
    def open(self) -> None:
        """Start streaming (idempotent); CameraError naming the ``[camera]`` field, or ConfigError for the
        extrinsics, before anything streams.
        """
        if self._pipe is not None:
            return
        s = self.settings
        extrinsics = s.extrinsics()
        rs = realsense_module()
        cfg = rs.config()
        if s.playback is not None:
            path = Path(s.playback)
            if not path.is_file():
                raise CameraError(
                    f"no such file {path} (the recording that stands in for the camera)", field="camera.playback"
                )
            self.description = f"playback {path}"
            cfg.enable_device_from_file(str(path), repeat_playback=s.playback_repeat)
        else:
            serial = _find_device(rs, s.serial)
            self.description = f"RealSense {serial}"
            cfg.enable_device(serial)
            cfg.enable_stream(rs.stream.color, s.width_px, s.height_px, rs.format.rgb8, s.fps)
            cfg.enable_stream(
                rs.stream.depth, s.depth_width_px or s.width_px, s.depth_height_px or s.height_px, rs.format.z16, s.fps
            )
        pipe = rs.pipeline()
        try:
            profile = pipe.start(cfg)
        except RuntimeError as exc:
            if s.playback is not None:
                raise CameraError(
                    f"pyrealsense2 {rs.__version__} cannot start {self.description}: {exc}", field="camera.playback"
                ) from exc
            raise CameraError(
                f"pyrealsense2 {rs.__version__} cannot start {self.description} with colour {s.width_px} x "
                f"{s.height_px} rgb8 and depth {s.depth_width_px or s.width_px} x {s.depth_height_px or s.height_px} "
                f"z16 at {s.fps} frames/s (rs-enumerate-devices lists the modes it offers): {exc}",
                field="camera.width_px",
            ) from exc
        try:
            self._setup(rs, profile, extrinsics)
            self._warm_up(pipe)
        except BaseException:
            _stop_quietly(pipe)
            raise
        self._rs, self._pipe = rs, pipe
        with self._cond:
            self._failure = None
            self._last_frame_s = time.monotonic()
        self._running.set()
        self._thread = threading.Thread(target=self._loop, name="realsense-capture", daemon=True)
        self._thread.start()
        log.info("camera %s: %d x %d, depth scale %g m", self.description, s.width_px, s.height_px, self.depth_scale_m)

    def close(self) -> None:
        """Stop the capture thread and the stream; safe twice."""
        self._running.clear()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=5 + POLL_MS / 1000)
        pipe, self._pipe = self._pipe, None
        if pipe is not None:
            _stop_quietly(pipe)
        with self._cond:
            self._session = None
            self._cond.notify_all()

    def __enter__(self) -> RealSenseCamera:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def camera(self) -> Camera:
        """The views' pinhole camera in the robot base frame (intrinsics from the stream, extrinsics configured)."""
        if self._camera is None:
            raise CameraError("not open; call open() first")
        return self._camera

    @property
    def failure(self) -> str | None:
        """Why the camera is failing now (no framesets for ``frame_timeout_s``, a processing error), or None."""
        with self._cond:
            return self._failure

    def _setup(self, rs: ModuleType, profile: Any, extrinsics: np.ndarray) -> None:
        s = self.settings
        color = depth = None
        for stream in profile.get_streams():
            if stream.stream_type() == rs.stream.color and color is None:
                color = stream.as_video_stream_profile()
            elif stream.stream_type() == rs.stream.depth and stream.format() == rs.format.z16 and depth is None:
                depth = stream.as_video_stream_profile()
        missing = [name for name, st in (("colour", color), ("depth (z16)", depth)) if st is None]
        if missing:
            raise CameraError(f"{self.description} has no {' and no '.join(missing)} stream", field="camera.playback")
        assert color is not None
        self._format = str(color.format()).rsplit(".", 1)[-1]
        if self._format not in COLOR_FORMATS:
            raise CameraError(
                f"{self.description}: colour format {self._format!r} is not one of {', '.join(COLOR_FORMATS)} "
                "(record the colour stream as rgb8)",
                field="camera.playback",
            )
        intr = color.get_intrinsics()
        if (int(intr.width), int(intr.height)) != (s.width_px, s.height_px):
            raise CameraError(
                f"{self.description} streams colour at {intr.width} x {intr.height}, the config asks for "
                f"{s.width_px} x {s.height_px}",
                field="camera.width_px",
            )
        coeffs = [float(c) for c in intr.coeffs]
        if any(c != 0.0 for c in coeffs):
            self.distortion = {"model": str(intr.model), "coeffs": coeffs}
            log.warning(
                "camera %s: the colour stream has lens distortion (%s, %s); its views are used as a pinhole",
                self.description,
                intr.model,
                coeffs,
            )
        self.depth_scale_m = float(profile.get_device().first_depth_sensor().get_depth_scale())
        if not (np.isfinite(self.depth_scale_m) and self.depth_scale_m > 0):
            raise CameraError(f"{self.description}: the depth scale is {self.depth_scale_m!r}", field="camera")
        self._camera = Camera(
            width_px=int(intr.width),
            height_px=int(intr.height),
            fx_px=float(intr.fx),
            fy_px=float(intr.fy),
            cx_px=float(intr.ppx) + 0.5,
            cy_px=float(intr.ppy) + 0.5,
            world_from_camera=extrinsics,
        )
        self._align = rs.align(rs.stream.color)
        mode = HOLE_FILLING[s.hole_filling]
        self._hole = None
        if mode is not None:
            self._hole = rs.hole_filling_filter()
            self._hole.set_option(rs.option.holes_fill, float(mode))

    def _warm_up(self, pipe: Any) -> None:
        """Drop ``warmup_frames`` framesets and see one more; CameraError when none comes within the timeout."""
        s = self.settings
        for k in range(s.warmup_frames + 1):
            deadline = time.monotonic() + s.frame_timeout_s
            while True:
                ok, frames = pipe.try_wait_for_frames(POLL_MS)
                if ok and frames.get_depth_frame() and frames.get_color_frame():
                    break
                if time.monotonic() > deadline:
                    raise CameraError(
                        f"{self.description} delivered no frameset with depth and colour within "
                        f"{s.frame_timeout_s} s of starting ({k} of {s.warmup_frames} warm-up framesets seen)",
                        field="camera.frame_timeout_s",
                    )
            if k == s.warmup_frames:
                self._process(frames, time.monotonic())  # the processing works on this stream

    # one execution ---------------------------------------------------------------------------------------------
    def begin(self, *, stop: StopSignal, video: bool) -> None:
        """Start gathering for one execution; CameraError (nothing has moved) when the camera is failing."""
        if self._pipe is None:
            raise CameraError("not open; call open() first")
        cam = self.camera
        with self._cond:
            if self._failure is not None:
                raise CameraError(f"{self._failure}; nothing moved")
            self._session = _Session(
                stop=stop,
                video=video,
                next_video_s=time.monotonic(),
                max_video_frames=max(1, MAX_FRAME_BYTES // (cam.width_px * cam.height_px * 3)),
            )

    def request(self, row: int) -> None:
        """The arm is at ``row`` now: its view is the next frameset that arrives (a row asked twice keeps the first)."""
        now = time.monotonic()
        with self._cond:
            session = self._session
            if session is not None and row not in session.views and row not in session.pending:
                session.pending[row] = now

    def end(self) -> Capture:
        """The execution's views and video; waits at most ``frame_timeout_s`` for the views still pending, then
        CameraError naming the rows.
        """
        deadline = time.monotonic() + self.settings.frame_timeout_s
        with self._cond:
            session = self._session
            if session is None:
                raise CameraError("end() without begin()")
            while session.pending or (session.video and not session.frames):
                left = deadline - time.monotonic()
                if left <= 0 or self._failure is not None:
                    self._session = None
                    why = self._failure or f"no frameset within {self.settings.frame_timeout_s} s"
                    rows = sorted(session.pending)
                    raise CameraError(f"{why}: no view for plan rows {rows}" if rows else f"{why}: no video frame")
                self._cond.wait(left)
            self._session = None
        video = np.stack(session.frames) if session.video else None
        return Capture(views=session.views, delays_s=session.delays_s, video=video, video_truncated=session.truncated)

    def abort(self) -> None:
        """Drop the execution's gathering (the motion stopped)."""
        with self._cond:
            self._session = None
            self._cond.notify_all()

    # the capture thread ----------------------------------------------------------------------------------------
    def _loop(self) -> None:
        pipe, timeout = self._pipe, self.settings.frame_timeout_s
        while self._running.is_set():
            try:
                ok, frames = pipe.try_wait_for_frames(POLL_MS)
            except RuntimeError as exc:  # the device went away
                ok, frames = False, None
                log.debug("camera %s: %s", self.description, exc)
                time.sleep(POLL_MS / 1000)
            now = time.monotonic()
            if ok and frames.get_depth_frame() and frames.get_color_frame():
                try:
                    self._on_frames(frames, now)
                except Exception as exc:  # a frameset that cannot be processed fails the camera, not the host
                    self._fail(f"{self.description}: {type(exc).__name__}: {exc}")
            elif now - self._last_frame_s > timeout:
                self._fail(f"{self.description} delivered no frameset with depth and colour for {timeout} s")
            del frames  # hand the frames back to librealsense's pool

    def _on_frames(self, frames: Any, now: float) -> None:
        with self._cond:
            self._last_frame_s = now
            if self._failure is not None:
                log.warning("camera %s: framesets arrive again", self.description)
                self._failure = None
            session = self._session
            due = session is not None and (
                any(t <= now for t in session.pending.values()) or (session.video and now >= session.next_video_s)
            )
        if not due or session is None:
            return
        view = self._process(frames, now)
        with self._cond:
            if self._session is not session:
                return
            for row in [r for r, t in session.pending.items() if t <= now]:
                session.views[row] = view
                session.delays_s[row] = now - session.pending.pop(row)
            if session.video and now >= session.next_video_s:
                if len(session.frames) < session.max_video_frames:
                    session.frames.append(view.rgb)
                else:
                    session.truncated = True
                session.next_video_s = max(session.next_video_s + 1.0 / self.settings.video_hz, now)
            self._cond.notify_all()

    def _process(self, frames: Any, now: float) -> View:
        """Align depth to colour, fill its holes, convert: a View whose arrays own their memory."""
        cam = self.camera
        aligned = self._align.process(frames)
        depth, color = aligned.get_depth_frame(), aligned.get_color_frame()
        if self._hole is not None:
            depth = self._hole.process(depth)
        units = np.asanyarray(depth.get_data())
        if units.shape != (cam.height_px, cam.width_px):
            raise CameraError(
                f"aligned depth is {units.shape[::-1]}, the colour stream {cam.width_px} x {cam.height_px}"
            )
        depth_m = units.astype(np.float32) * np.float32(self.depth_scale_m)
        depth_m[units == 0] = np.nan
        rgb = to_rgb(self._format, np.asanyarray(color.get_data()), width_px=cam.width_px, height_px=cam.height_px)
        return View(rgb=rgb, depth_m=depth_m, received_s=now, frame_number=int(color.get_frame_number()))

    def _fail(self, reason: str) -> None:
        with self._cond:
            first = self._failure is None
            self._failure = reason
            session = self._session
            self._cond.notify_all()
        if first:
            log.error("camera failed: %s", reason)
        if session is not None and session.stop.set("fault", f"the camera failed: {reason}; the arm was stopped"):
            log.error("camera failed during a motion: stopping the arm")


def _find_device(rs: ModuleType, serial: str) -> str:
    """The serial number of the device to open; CameraError naming ``camera.serial`` when it is not connected."""
    try:
        devices = list(rs.context().query_devices())
    except RuntimeError as exc:
        raise CameraError(f"cannot list RealSense devices: {exc}", field="camera.serial") from exc
    serials = [str(d.get_info(rs.camera_info.serial_number)) for d in devices]
    if not serials:
        raise CameraError(
            "no RealSense device is connected (check the USB 3 cable and `rs-enumerate-devices`, and that libusb-1.0-0 "
            "is installed); set camera.playback to a recording to dry-run the host without one",
            field="camera.serial",
        )
    if serial == "first":
        return serials[0]
    if serial not in serials:
        raise CameraError(
            f"no RealSense device with serial {serial}; connected: {', '.join(serials)}", field="camera.serial"
        )
    return serial


def _stop_quietly(pipe: Any) -> None:
    try:
        pipe.stop()
    except RuntimeError:  # never started, or already stopped
        pass
