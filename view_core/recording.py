"""RGB-D recordings on disk: the ``viewil-rgbd`` format, a streaming reader and a writer.

A recording is a folder::

    DIR/
      recording.json          the sidecar (below)
      color/000000.png        frame 0, 8-bit RGB (3 channels), W x H
      depth/000000.png        frame 0, 16-bit single channel, W x H: depth along the optical axis in units of
      ...                     ``depth_scale_m`` metres (default 0.001: millimetres); 0 = no reading (a hole)
      segmentation/000000.png optional (simulated recordings only): 16-bit single channel, W x H, label ids

``recording.json`` (JSON, NaN and Infinity refused)::

    {"format": "viewil-rgbd", "version": 1,
     "n_frames": N, "width_px": W, "height_px": H,
     "times_s": [t0, t1, ...],                 N finite seconds, strictly increasing
     "intrinsics": {"fx_px": ..., "fy_px": ..., "cx_px": ..., "cy_px": ...},   pinhole, OpenCV axes
     "base_from_camera": [[...4...] x 4],      camera-to-robot-base rigid transform (Camera.world_from_camera)
     "depth_scale_m": 0.001,                   metres per depth unit, > 0
     "provenance": {...},                      free-form JSON object: who or what recorded it, when, with what
     "segmentation_labels": {"1": "hand", ...}}   optional: label id -> name, ids 1..K, all named

Frame ``i``'s files are ``color/{i:06d}.png``, ``depth/{i:06d}.png`` (and ``segmentation/{i:06d}.png``). Pixel
(u, v) is column u, row v.

Segmentation (simulator truth). A simulator knows which object every pixel shows; a camera does not. A recording
made in simulation may carry that as a third stream: per frame a 16-bit label image, 0 where no labelled thing
is seen, else an id that ``segmentation_labels`` names. The names are the objects' palette labels (``cup``,
``orange``, ...: several objects may share one, each with its own id), ``hand`` (the demonstrator's glove and
fingers) and ``hand_palm`` (the glove's palm, whose centre is the simulated wrist). The stream exists exactly when
the sidecar has ``segmentation_labels``. Only the ``sim-truth`` detectors read it, for ablations (the method on a
real video has no such thing); real recordings never carry it.

Depth holes. A 0 in a depth PNG means "no reading" (a sensor hole, or a point beyond the 16-bit range when it
was written). It is never read as 0 m: ``Frame.depth_m`` holds NaN there. ``fill_depth_holes`` fills each hole
from the nearest valid pixel (Euclidean pixel distance, ties broken by a fixed offset order) within a square window
of ``radius_px``; a hole with no valid pixel that close stays NaN. ``depth_at`` reads one pixel the same way (the
median of the valid pixels nearest to it). Callers decide what a NaN that remains means (skip the frame, or
interpolate over time and flag it).

Errors. Opening checks the sidecar (format, version, every field's type and value, finite numbers, increasing
times, positive intrinsics, a rigid 4 x 4 extrinsic, segmentation labels numbered 1..K with non-empty names, that
every frame's files exist); reading a frame checks that its files decode, their size matches the sidecar's, the
colour PNG has 3 channels of 8 bits, the depth and segmentation PNGs one channel of 16 bits, and no segmentation id
exceeds K. Each failure raises ``RecordingError`` naming the file and, where there is one, the frame.

Frames are read one at a time (``Recording.frame(i)``, iteration): a video is never held in memory whole. PNG
encoding uses OpenCV (``cv2``), imported only when a frame is read or written ("pip install 'viewil[vision]'").
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType, ModuleType
from typing import Any

import numpy as np

from view_core.errors import RecordingError, ShapeError
from view_core.model import Camera

__all__ = [
    "FORMAT",
    "VERSION",
    "SIDECAR",
    "DEFAULT_DEPTH_SCALE_M",
    "RecordingError",
    "Frame",
    "Recording",
    "RecordingWriter",
    "open_recording",
    "HAND_LABEL",
    "HAND_PALM_LABEL",
    "color_name",
    "depth_name",
    "segmentation_name",
    "check_segmentation_labels",
    "fill_depth_holes",
    "depth_at",
]

FORMAT = "viewil-rgbd"
VERSION = 1
SIDECAR = "recording.json"
#: metres per depth unit unless a writer says otherwise: millimetres, so 16 bits cover 0.001-65.535 m
DEFAULT_DEPTH_SCALE_M = 0.001
COLOR_DIR = "color"
DEPTH_DIR = "depth"
SEGMENTATION_DIR = "segmentation"
#: segmentation names of the demonstrator's hand (glove and fingers) and of its palm (whose centre is the wrist)
HAND_LABEL = "hand"
HAND_PALM_LABEL = "hand_palm"
#: the largest segmentation id a 16-bit label image holds
_MAX_LABEL_ID = int(np.iinfo(np.uint16).max)
#: a rotation whose R^T R differs from I by more than this is not a rigid transform
_RIGID_TOL = 1e-4


def _cv2() -> ModuleType:
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - opencv comes with the vision and all extras
        raise ImportError(
            "opencv is needed to read and write recordings' PNG frames: pip install 'viewil[vision]'"
        ) from exc
    return cv2


def color_name(index: int) -> str:
    """Frame ``index``'s colour file, relative to the recording folder."""
    return f"{COLOR_DIR}/{index:06d}.png"


def depth_name(index: int) -> str:
    """Frame ``index``'s depth file, relative to the recording folder."""
    return f"{DEPTH_DIR}/{index:06d}.png"


def segmentation_name(index: int) -> str:
    """Frame ``index``'s segmentation file (simulated recordings only), relative to the recording folder."""
    return f"{SEGMENTATION_DIR}/{index:06d}.png"


_NO_LABELS: Mapping[int, str] = MappingProxyType({})


@dataclass(frozen=True, kw_only=True)
class Frame:
    """One RGB-D frame. rgb: (H, W, 3) uint8; depth_m: (H, W) float32 metres along the optical axis, NaN at holes.

    segmentation: (H, W) uint16 label ids, 0 = nothing (simulator truth, module docstring), or None where the
    recording has none; segmentation_labels: id -> name of those ids (empty without a segmentation).
    """

    index: int
    time_s: float
    rgb: np.ndarray
    depth_m: np.ndarray
    segmentation: np.ndarray | None = None
    segmentation_labels: Mapping[int, str] = field(default_factory=lambda: _NO_LABELS)

    def __post_init__(self) -> None:
        rgb, depth, seg = np.asarray(self.rgb), np.asarray(self.depth_m), self.segmentation
        if rgb.ndim != 3 or rgb.shape[2] != 3 or depth.shape != rgb.shape[:2]:
            raise ShapeError(f"Frame: rgb expected (H, W, 3) and depth_m (H, W), got {rgb.shape} and {depth.shape}")
        if seg is not None and np.shape(seg) != rgb.shape[:2]:
            raise ShapeError(f"Frame: segmentation expected shape {rgb.shape[:2]}, got {np.shape(seg)}")

    @property
    def width_px(self) -> int:
        """W, the image's width in pixels."""
        return int(self.rgb.shape[1])

    @property
    def height_px(self) -> int:
        """H, the image's height in pixels."""
        return int(self.rgb.shape[0])

    def crop(self, x0: int, y0: int, x1: int, y1: int) -> Frame:
        """Columns x0..x1-1 and rows y0..y1-1 (pixel edges, as detection boxes are) of every array, copied, as a Frame
        with the same index, time and labels; a detector's pixels in it are relative to (x0, y0).
        """
        edges = (x0, y0, x1, y1)
        if any(isinstance(v, bool) or not isinstance(v, int | np.integer) for v in edges):
            raise ShapeError(f"Frame.crop: expected integer pixel edges x0, y0, x1, y1, got {edges!r}")
        x0, y0, x1, y1 = (int(v) for v in edges)
        if not (0 <= x0 < x1 <= self.width_px and 0 <= y0 < y1 <= self.height_px):
            raise ShapeError(
                f"Frame.crop: ({x0}, {y0}, {x1}, {y1}) is not a non-empty box inside the "
                f"{self.width_px} x {self.height_px} (W x H) frame"
            )
        seg = self.segmentation
        return Frame(
            index=self.index,
            time_s=self.time_s,
            rgb=np.ascontiguousarray(self.rgb[y0:y1, x0:x1]),
            depth_m=np.ascontiguousarray(self.depth_m[y0:y1, x0:x1]),
            segmentation=None if seg is None else np.ascontiguousarray(seg[y0:y1, x0:x1]),
            segmentation_labels=self.segmentation_labels,
        )


# the sidecar -------------------------------------------------------------------------------------------------------
def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a finite number")


def _number(sidecar: Path, key: str, value: Any, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise RecordingError(f"{key}: expected a finite number, got {value!r}", path=sidecar)
    if positive and value <= 0:
        raise RecordingError(f"{key}: expected a number > 0, got {value!r}", path=sidecar)
    return float(value)


def _integer(sidecar: Path, key: str, value: Any, *, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise RecordingError(f"{key}: expected an integer >= {minimum}, got {value!r}", path=sidecar)
    return int(value)


def _check_times(sidecar: Path, times: Any, n_frames: int) -> np.ndarray:
    if not isinstance(times, list) or len(times) != n_frames:
        got = f"{len(times)} values" if isinstance(times, list) else repr(times)
        raise RecordingError(f"times_s: expected a list of n_frames = {n_frames} numbers, got {got}", path=sidecar)
    t = np.array([_number(sidecar, f"times_s[{i}]", v) for i, v in enumerate(times)], dtype=np.float64)
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0])
        raise RecordingError(
            f"times_s must be strictly increasing: t[{i}] = {t[i]} >= t[{i + 1}] = {t[i + 1]}",
            path=sidecar,
            frame=i + 1,
        )
    t.setflags(write=False)
    return t


def _check_extrinsic(sidecar: Path, value: Any) -> np.ndarray:
    key = "base_from_camera"
    rows_ok = isinstance(value, list) and len(value) == 4 and all(isinstance(r, list) and len(r) == 4 for r in value)
    if not rows_ok:
        raise RecordingError(f"{key}: expected a 4 x 4 list of numbers, got {value!r}", path=sidecar)
    T = np.array([[_number(sidecar, f"{key}[{i}][{j}]", v) for j, v in enumerate(r)] for i, r in enumerate(value)])
    R = T[:3, :3]
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]) or not np.allclose(R.T @ R, np.eye(3), atol=_RIGID_TOL):
        raise RecordingError(f"{key}: not a rigid transform (rotation and translation): {T.tolist()}", path=sidecar)
    if np.linalg.det(R) < 0:
        raise RecordingError(f"{key}: the rotation is a reflection (det < 0): {T.tolist()}", path=sidecar)
    return T


def check_segmentation_labels(labels: Any, *, where: str) -> dict[int, str]:
    """``labels`` (id -> name, ids int or decimal str) as {int: str} with ids exactly 1..K and non-empty names, or
    ValueError saying what is wrong (``where`` names the owner in the message).
    """
    if not isinstance(labels, Mapping) or not labels:
        raise ValueError(f"{where}: expected a non-empty object of label id -> name, got {labels!r}")
    out: dict[int, str] = {}
    for key, name in labels.items():
        text = str(key)
        digits = text.isascii() and text.isdigit() and str(int(text)) == text
        ok = (isinstance(key, int) and not isinstance(key, bool)) or (isinstance(key, str) and digits)
        if not ok or not 1 <= int(text) <= _MAX_LABEL_ID:
            raise ValueError(f"{where}: label id {key!r} is not an integer in 1-{_MAX_LABEL_ID}")
        if not isinstance(name, str) or not name:
            raise ValueError(f"{where}: label {key!r} has the name {name!r}, expected a non-empty string")
        if int(text) in out:
            raise ValueError(f"{where}: label id {int(text)} is given twice")
        out[int(text)] = name
    if sorted(out) != list(range(1, len(out) + 1)):
        raise ValueError(f"{where}: label ids must be 1..{len(out)}, each once, got {sorted(out)}")
    return dict(sorted(out.items()))


def _parse_sidecar(sidecar: Path) -> dict[str, Any]:
    try:
        text = sidecar.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RecordingError("no such file: not a viewil-rgbd recording (or an unfinished one)", path=sidecar) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingError(f"cannot read: {exc}", path=sidecar) from exc
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except ValueError as exc:  # json.JSONDecodeError is a ValueError, and so is a NaN / Infinity
        raise RecordingError(f"not valid JSON: {exc}", path=sidecar) from exc
    if not isinstance(data, dict):
        raise RecordingError(f"expected a JSON object, got {type(data).__name__}", path=sidecar)
    if data.get("format") != FORMAT:
        raise RecordingError(f"format: expected {FORMAT!r}, got {data.get('format')!r}", path=sidecar)
    version = data.get("version")
    if isinstance(version, bool) or version != VERSION:
        raise RecordingError(f"version: this reader knows version {VERSION}, got {version!r}", path=sidecar)
    missing = [
        k
        for k in ("n_frames", "width_px", "height_px", "times_s", "intrinsics", "base_from_camera", "depth_scale_m")
        if k not in data
    ]
    if missing:
        raise RecordingError(f"missing field(s): {', '.join(missing)}", path=sidecar)
    return data


def _read_meta(root: Path) -> tuple[Camera, np.ndarray, float, dict[str, Any], Mapping[int, str]]:
    sidecar = root / SIDECAR
    data = _parse_sidecar(sidecar)
    n = _integer(sidecar, "n_frames", data["n_frames"], minimum=1)
    width = _integer(sidecar, "width_px", data["width_px"], minimum=1)
    height = _integer(sidecar, "height_px", data["height_px"], minimum=1)
    times = _check_times(sidecar, data["times_s"], n)
    intr = data["intrinsics"]
    keys = ("fx_px", "fy_px", "cx_px", "cy_px")
    if not isinstance(intr, dict) or any(k not in intr for k in keys):
        raise RecordingError(f"intrinsics: expected an object with {', '.join(keys)}, got {intr!r}", path=sidecar)
    fx, fy = (_number(sidecar, f"intrinsics.{k}", intr[k], positive=True) for k in ("fx_px", "fy_px"))
    cx, cy = (_number(sidecar, f"intrinsics.{k}", intr[k]) for k in ("cx_px", "cy_px"))
    T = _check_extrinsic(sidecar, data["base_from_camera"])
    scale = _number(sidecar, "depth_scale_m", data["depth_scale_m"], positive=True)
    provenance = data.get("provenance", {})
    if not isinstance(provenance, dict):
        raise RecordingError(f"provenance: expected a JSON object, got {provenance!r}", path=sidecar)
    labels: Mapping[int, str] = _NO_LABELS
    if "segmentation_labels" in data:
        try:
            checked = check_segmentation_labels(data["segmentation_labels"], where="segmentation_labels")
            labels = MappingProxyType(checked)
        except ValueError as exc:
            raise RecordingError(str(exc), path=sidecar) from None
    names = (color_name, depth_name, segmentation_name) if labels else (color_name, depth_name)
    for i in range(n):
        for name_of in names:
            if not (root / name_of(i)).is_file():
                raise RecordingError("missing frame file", path=root / name_of(i), frame=i)
    camera = Camera(width_px=width, height_px=height, fx_px=fx, fy_px=fy, cx_px=cx, cy_px=cy, world_from_camera=T)
    return camera, times, scale, provenance, labels


# reading -----------------------------------------------------------------------------------------------------------
class Recording:
    """A recording opened for reading (``open_recording``): the sidecar is checked at once, frames read on demand.

    camera: intrinsics and camera pose in the robot base frame; times_s: (N,) seconds, strictly increasing;
    depth_scale_m: metres per depth unit in the PNGs; provenance: the sidecar's free-form object;
    segmentation_labels: id -> name of the segmentation stream (read-only; empty when the recording has none).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise RecordingError("not a folder: a viewil-rgbd recording is a folder with recording.json", path=path)
        self.camera, self.times_s, self.depth_scale_m, self.provenance, self.segmentation_labels = _read_meta(self.path)

    @property
    def has_segmentation(self) -> bool:
        """Whether the recording carries the simulator's segmentation stream (module docstring)."""
        return bool(self.segmentation_labels)

    def __len__(self) -> int:
        return int(self.times_s.shape[0])

    def __repr__(self) -> str:
        cam = self.camera
        return f"Recording({str(self.path)!r}, {len(self)} frames, {cam.width_px}x{cam.height_px})"

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self.frame(i)

    def _decode(self, name: str, index: int, flags: int) -> np.ndarray:
        cv2 = _cv2()
        file = self.path / name
        try:
            raw = np.fromfile(file, dtype=np.uint8)
        except OSError as exc:
            raise RecordingError(f"cannot read: {exc}", path=file, frame=index) from exc
        image = cv2.imdecode(raw, flags) if raw.size else None
        if image is None:
            raise RecordingError("not a readable PNG image", path=file, frame=index)
        h, w = image.shape[:2]
        if (w, h) != (self.camera.width_px, self.camera.height_px):
            raise RecordingError(
                f"image is {w} x {h} (W x H), the sidecar says {self.camera.width_px} x {self.camera.height_px}",
                path=file,
                frame=index,
            )
        return np.asarray(image)

    def color(self, index: int) -> np.ndarray:
        """Frame ``index``'s colour image: (H, W, 3) uint8 RGB."""
        index = self._index(index)
        cv2 = _cv2()
        name = color_name(index)
        bgr = self._decode(name, index, cv2.IMREAD_UNCHANGED)
        if bgr.ndim != 3 or bgr.shape[2] != 3 or bgr.dtype != np.uint8:
            raise RecordingError(
                f"expected 8-bit RGB (3 channels), got {bgr.dtype} with shape {bgr.shape}",
                path=self.path / name,
                frame=index,
            )
        return np.ascontiguousarray(bgr[:, :, ::-1])

    def depth_m(self, index: int) -> np.ndarray:
        """Frame ``index``'s depth: (H, W) float32 metres along the optical axis, NaN where the PNG holds 0."""
        index = self._index(index)
        cv2 = _cv2()
        name = depth_name(index)
        raw = self._decode(name, index, cv2.IMREAD_UNCHANGED)
        if raw.ndim != 2 or raw.dtype != np.uint16:
            raise RecordingError(
                f"expected a 16-bit single-channel depth image, got {raw.dtype} with shape {raw.shape}",
                path=self.path / name,
                frame=index,
            )
        depth = raw.astype(np.float32) * np.float32(self.depth_scale_m)
        depth[raw == 0] = np.nan
        return depth

    def segmentation(self, index: int) -> np.ndarray:
        """Frame ``index``'s segmentation: (H, W) uint16 label ids (0: nothing). Simulated recordings only."""
        index = self._index(index)
        if not self.has_segmentation:
            raise RecordingError(
                "this recording has no segmentation stream (simulator truth: only simulated recordings made with "
                "viewil demo record --labels carry one)",
                path=self.path / SIDECAR,
            )
        cv2 = _cv2()
        name = segmentation_name(index)
        ids = self._decode(name, index, cv2.IMREAD_UNCHANGED)
        if ids.ndim != 2 or ids.dtype != np.uint16:
            raise RecordingError(
                f"expected a 16-bit single-channel label image, got {ids.dtype} with shape {ids.shape}",
                path=self.path / name,
                frame=index,
            )
        top, k = int(ids.max()), len(self.segmentation_labels)
        if top > k:
            v, u = (int(a[0]) for a in np.nonzero(ids == top))
            raise RecordingError(
                f"label id {top} at pixel ({u}, {v}) has no name: segmentation_labels names 1..{k}",
                path=self.path / name,
                frame=index,
            )
        return ids

    def frame(self, index: int) -> Frame:
        """Frame ``index`` (0 <= index < N), read from disk now (with its segmentation where the recording has one)."""
        index = self._index(index)
        return Frame(
            index=index,
            time_s=float(self.times_s[index]),
            rgb=self.color(index),
            depth_m=self.depth_m(index),
            segmentation=self.segmentation(index) if self.has_segmentation else None,
            segmentation_labels=self.segmentation_labels,
        )

    def _index(self, index: int) -> int:
        if isinstance(index, bool) or not isinstance(index, int | np.integer) or not 0 <= index < len(self):
            raise IndexError(f"{self.path}: frame {index!r} out of range: the recording has {len(self)} frames")
        return int(index)


def open_recording(path: str | Path) -> Recording:
    """Open the recording in folder ``path`` (the sidecar is checked now; frames are read when asked for)."""
    return Recording(path)


# writing -----------------------------------------------------------------------------------------------------------
@dataclass(kw_only=True)
class RecordingWriter:
    """Writes a recording frame by frame; the sidecar is written by ``close`` (a context manager closes it).

    path: the folder (created; it must be empty or absent); camera: intrinsics and camera pose in the base frame;
    depth_scale_m: metres per depth unit; provenance: a JSON-serialisable object (who, what, when);
    png_compression: zlib level 0-9 of the PNGs (lower is faster, larger); segmentation_labels: id -> name (ids
    1..K) of a simulator's segmentation stream, which every ``write`` then carries; None: no such stream.
    A recording whose writer was never closed has no ``recording.json`` and does not open.
    """

    path: Path
    camera: Camera
    depth_scale_m: float = DEFAULT_DEPTH_SCALE_M
    provenance: Mapping[str, Any] = field(default_factory=dict)
    png_compression: int = 3
    segmentation_labels: Mapping[int, str] | None = None
    _times: list[float] = field(default_factory=list, init=False, repr=False)
    _closed: bool = field(default=False, init=False, repr=False)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if not (isinstance(self.depth_scale_m, int | float) and math.isfinite(self.depth_scale_m)):
            raise ShapeError(f"RecordingWriter.depth_scale_m: expected a finite number, got {self.depth_scale_m!r}")
        if self.depth_scale_m <= 0:
            raise ShapeError(f"RecordingWriter.depth_scale_m: expected > 0 metres, got {self.depth_scale_m!r}")
        if not 0 <= self.png_compression <= 9:
            raise ShapeError(f"RecordingWriter.png_compression: expected 0-9, got {self.png_compression!r}")
        self.provenance = dict(self.provenance)
        json.dumps(self.provenance, allow_nan=False)  # fail now, not at close, on what JSON cannot hold
        if self.segmentation_labels is not None:
            try:
                labels = check_segmentation_labels(self.segmentation_labels, where="segmentation_labels")
            except ValueError as exc:
                raise ShapeError(f"RecordingWriter.{exc}") from None
            self.segmentation_labels = MappingProxyType(labels)
        cam = self.camera
        for name in ("fx_px", "fy_px", "cx_px", "cy_px"):
            v = getattr(cam, name)
            if not math.isfinite(v) or (name in ("fx_px", "fy_px") and v <= 0):
                raise ShapeError(f"RecordingWriter.camera.{name}: expected a finite (positive) number, got {v!r}")
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise RecordingError("already exists and is not an empty folder; choose a new one", path=self.path)
        (self.path / COLOR_DIR).mkdir(parents=True, exist_ok=True)
        (self.path / DEPTH_DIR).mkdir(exist_ok=True)
        if self.segmentation_labels is not None:
            (self.path / SEGMENTATION_DIR).mkdir(exist_ok=True)

    def __len__(self) -> int:
        return len(self._times)

    def write(
        self, time_s: float, rgb: np.ndarray, depth_m: np.ndarray, segmentation: np.ndarray | None = None
    ) -> None:
        """Append a frame. rgb: (H, W, 3) uint8; depth_m: (H, W) metres; NaN, inf and values <= 0 are holes;
        segmentation: (H, W) integer label ids in 0..K, exactly when the writer has ``segmentation_labels``.

        A depth beyond the 16-bit range (65535 x depth_scale_m) is an error rather than a silently clipped value.
        """
        if self._closed:
            raise RecordingError("write() after close()", path=self.path)
        index = len(self._times)
        cam = self.camera
        shape = (cam.height_px, cam.width_px)
        t = float(time_s)
        if not math.isfinite(t) or (self._times and t <= self._times[-1]):
            last = self._times[-1] if self._times else None
            raise ShapeError(f"frame {index}: time_s must be finite and after the last frame's ({last}), got {t}")
        rgb = np.asarray(rgb)
        if rgb.shape != (*shape, 3) or rgb.dtype != np.uint8:
            raise ShapeError(
                f"frame {index}: rgb expected ({shape[0]}, {shape[1]}, 3) uint8, got {rgb.shape} {rgb.dtype}"
            )
        depth = np.asarray(depth_m)
        if depth.shape != shape:
            raise ShapeError(f"frame {index}: depth_m expected shape {shape}, got {depth.shape}")
        # in float64, in place, in as few passes as the rule allows (the writer keeps pace with a renderer): NaN,
        # inf and values <= 0 are holes (0); a valid reading below one unit is the smallest reading (1), not a hole
        with np.errstate(invalid="ignore"):
            units = np.divide(depth, self.depth_scale_m, dtype=np.float64)
            np.nan_to_num(units, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
            positive = units > 0
            np.rint(units, out=units)
            np.maximum(units, positive, out=units)
        if units.size and units.max() > np.iinfo(np.uint16).max:
            top = float(np.max(depth[np.isfinite(depth)]))
            raise ShapeError(
                f"frame {index}: depth {top} m exceeds the 16-bit range at depth_scale_m = {self.depth_scale_m} "
                f"({np.iinfo(np.uint16).max * self.depth_scale_m} m)"
            )
        cv2 = _cv2()
        bgr = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)  # OpenCV writes BGR; it frees the GIL
        images = [(color_name(index), bgr), (depth_name(index), units.astype(np.uint16))]
        if self.segmentation_labels is not None or segmentation is not None:
            images.append((segmentation_name(index), self._label_image(index, shape, segmentation)))
        params = [cv2.IMWRITE_PNG_COMPRESSION, int(self.png_compression)]
        if hasattr(cv2, "IMWRITE_PNG_FILTER"):  # OpenCV >= 4.10
            # every row filtered with "Sub" (each byte minus its left neighbour's) instead of libpng's choice among
            # the five filters per row: on 640 x 480 simulated frames (2026-12-18) the files were within 1% of the
            # size, encoding 8.8 ms instead of 14.8 (colour), 1.5 instead of 3.3 (depth), 1.2 instead of 4.0 (labels)
            params += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB]
        for name, image in images:
            ok, buf = cv2.imencode(".png", np.ascontiguousarray(image), params)
            if not ok:  # pragma: no cover - opencv encodes any uint8 / uint16 array
                raise RecordingError("PNG encoding failed", path=self.path / name, frame=index)
            buf.tofile(self.path / name)
        self._times.append(t)

    def _label_image(self, index: int, shape: tuple[int, int], segmentation: np.ndarray | None) -> np.ndarray:
        if self.segmentation_labels is None:
            raise ShapeError(f"frame {index}: a segmentation was given, but the writer has no segmentation_labels")
        if segmentation is None:
            raise ShapeError(f"frame {index}: segmentation missing: the writer has segmentation_labels")
        ids = np.asarray(segmentation)
        if ids.shape != shape or not np.issubdtype(ids.dtype, np.integer):
            raise ShapeError(f"frame {index}: segmentation expected {shape} integer ids, got {ids.shape} {ids.dtype}")
        lo, hi, k = int(ids.min()), int(ids.max()), len(self.segmentation_labels)
        if lo < 0 or hi > k:
            raise ShapeError(f"frame {index}: segmentation ids must lie in 0..{k} (0: nothing), got {lo}..{hi}")
        return ids.astype(np.uint16, copy=False)

    def close(self) -> None:
        """Write ``recording.json`` (atomically). Safe to call twice; a recording needs at least one frame."""
        if self._closed:
            return
        if not self._times:
            raise RecordingError("no frames were written; a recording needs at least one", path=self.path)
        cam = self.camera
        data = {
            "format": FORMAT,
            "version": VERSION,
            "n_frames": len(self._times),
            "width_px": cam.width_px,
            "height_px": cam.height_px,
            "times_s": self._times,
            "intrinsics": {"fx_px": cam.fx_px, "fy_px": cam.fy_px, "cx_px": cam.cx_px, "cy_px": cam.cy_px},
            "base_from_camera": np.asarray(cam.world_from_camera).tolist(),
            "depth_scale_m": self.depth_scale_m,
            "provenance": self.provenance,
        }
        if self.segmentation_labels is not None:
            data["segmentation_labels"] = {str(k): v for k, v in self.segmentation_labels.items()}
        tmp = self.path / (SIDECAR + ".tmp")
        tmp.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n", encoding="utf-8")
        os.replace(tmp, self.path / SIDECAR)
        self._closed = True

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()  # an exception leaves no sidecar: the half-written recording does not open


# depth holes -------------------------------------------------------------------------------------------------------
def _offsets(radius_px: int) -> list[tuple[int, int]]:
    r = range(-radius_px, radius_px + 1)
    offs = [(dy, dx) for dy in r for dx in r if (dy, dx) != (0, 0)]
    return sorted(offs, key=lambda o: (o[0] ** 2 + o[1] ** 2, o[0], o[1]))


def fill_depth_holes(depth_m: np.ndarray, *, radius_px: int = 2) -> np.ndarray:
    """A copy of ``depth_m`` (H, W) with each NaN replaced by the nearest valid pixel within ``radius_px``.

    Nearest: smallest Euclidean pixel distance within the (2r+1) x (2r+1) window, ties broken by row, then column
    offset; holes with no valid pixel in the window stay NaN. Valid pixels are never changed.
    """
    d = np.asarray(depth_m)
    if d.ndim != 2:
        raise ShapeError(f"fill_depth_holes: depth_m expected shape (H, W), got {d.shape}")
    if isinstance(radius_px, bool) or not isinstance(radius_px, int) or radius_px < 0:
        raise ShapeError(f"fill_depth_holes: radius_px expected an integer >= 0, got {radius_px!r}")
    out = np.array(d, dtype=np.float32 if d.dtype == np.float32 else np.float64, copy=True)
    holes = np.isnan(out)
    if not holes.any() or radius_px == 0:
        return out
    h, w = out.shape
    src = np.pad(out, radius_px, constant_values=np.nan)
    todo = holes.copy()
    for dy, dx in _offsets(radius_px):
        shifted = src[radius_px + dy : radius_px + dy + h, radius_px + dx : radius_px + dx + w]
        take = todo & ~np.isnan(shifted)
        out[take] = shifted[take]
        todo &= ~take
        if not todo.any():
            break
    return out


def depth_at(depth_m: np.ndarray, pixels: np.ndarray, *, radius_px: int = 2) -> np.ndarray:
    """Depth at ``pixels`` (N, 2) (u, v) -> (N,) metres: the pixel's own reading, else the median of the valid
    readings at the smallest distance within ``radius_px`` (the same window as ``fill_depth_holes``); NaN when
    there is none, or when the pixel lies outside the image. A pixel (u, v) is read at column floor(u), row floor(v).
    """
    d = np.asarray(depth_m)
    if d.ndim != 2:
        raise ShapeError(f"depth_at: depth_m expected shape (H, W), got {d.shape}")
    uv = np.atleast_2d(np.asarray(pixels, dtype=np.float64))
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ShapeError(f"depth_at: pixels expected shape (N, 2), got {np.asarray(pixels).shape}")
    h, w = d.shape
    out = np.full(uv.shape[0], np.nan)
    rings: dict[int, list[tuple[int, int]]] = {}
    for dy, dx in _offsets(radius_px):
        rings.setdefault(dy * dy + dx * dx, []).append((dy, dx))
    for k, (u, v) in enumerate(uv):
        if not (np.isfinite(u) and np.isfinite(v) and 0 <= u < w and 0 <= v < h):
            continue
        col, row = int(u), int(v)
        if not np.isnan(d[row, col]):
            out[k] = float(d[row, col])
            continue
        for _, ring in sorted(rings.items()):
            vals = [
                float(d[row + dy, col + dx])
                for dy, dx in ring
                if 0 <= row + dy < h and 0 <= col + dx < w and not np.isnan(d[row + dy, col + dx])
            ]
            if vals:
                out[k] = float(np.median(vals))
                break
    return out
