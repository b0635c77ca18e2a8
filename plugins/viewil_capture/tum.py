"""Import a folder in the TUM RGB-D convention into a ``viewil-rgbd`` recording, one frame at a time.

The TUM layout (Sturm et al., 2012)::

    SRC/
      rgb.txt        "timestamp filename" a line, seconds ('#' starts a comment): "1305031102.17 rgb/1305031102.17.png"
      depth.txt      the same for depth/
      rgb/*.png      8-bit colour
      depth/*.png    16-bit, one channel; value / depth_factor = metres (5000 in the dataset), 0 = no reading

Pairs. With ``associations`` (a file of "t_rgb rgb_file t_depth depth_file" lines, as the benchmark's
``associate.py`` writes) those pairs are used as given. Otherwise each colour frame is paired with the depth frame
nearest in time, one-to-one, best pairs first (``associate.py``'s rule), and pairs further apart than ``max_dt_s``
are dropped; the colour frames left unpaired are counted in the provenance. Times are the colour frame's, from the
first pair's.

Depth is written with ``depth_scale_m = 1 / depth_factor``, so the 16-bit values are kept exactly.

Intrinsics: TUM folders carry none; they are given (``Intrinsics``) in OpenCV's pixel convention, as the dataset's
pages and calibration tools report them (the top-left pixel's centre at (0, 0)), and stored in viewil's (its
centre at (0.5, 0.5): ``cx_px = cx + 0.5``). Lens distortion is not modelled (TUM's fr3 sequences are already
undistorted). Extrinsics: ``base_from_camera`` (4, 4), else identity with a ``CaptureWarning``, until
``viewil calibrate`` sets them.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from view_core.errors import ConfigError, RecordingError
from view_core.model import Camera
from view_core.recording import RecordingWriter
from viewil_capture.common import CaptureWarning, ImportSummary, identity_extrinsics

__all__ = ["Intrinsics", "read_list", "associate", "import_tum"]

#: TUM depth PNGs: 5000 units per metre
TUM_DEPTH_FACTOR = 5000.0
#: associate.py's default: pairs further apart than this (seconds) are not pairs
DEFAULT_MAX_DT_S = 0.02


def cv2_module() -> ModuleType:
    """OpenCV, imported on first use."""
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - opencv comes with the vision extra
        raise ImportError("opencv is needed to read TUM PNG frames: pip install 'viewil[vision]'") from exc
    return cv2


@dataclass(frozen=True, kw_only=True)
class Intrinsics:
    """Pinhole intrinsics in OpenCV's pixel convention (module docstring): fx, fy, cx, cy in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"intrinsics: {name} must be a finite number, got {v!r}", key=name)
        if self.fx <= 0 or self.fy <= 0:
            raise ConfigError(f"intrinsics: fx and fy must be > 0, got {self.fx} and {self.fy}", key="fx")

    @classmethod
    def load(cls, path: str | Path) -> Intrinsics:
        """A JSON file ``{"fx": ..., "fy": ..., "cx": ..., "cy": ...}`` (other keys, e.g. distortion, refused)."""
        source = str(path)
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{source}: cannot read intrinsics: {exc}", source=source) from exc
        keys = {"fx", "fy", "cx", "cy"}
        if not isinstance(data, dict) or set(data) != keys:
            got = sorted(data) if isinstance(data, dict) else type(data).__name__
            raise ConfigError(f"{source}: expected exactly the keys cx, cy, fx, fy, got {got}", source=source)
        try:
            return cls(**data)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}", source=source, key=exc.key) from None

    def camera(self, width_px: int, height_px: int, base_from_camera: np.ndarray) -> Camera:
        """Viewil's ``Camera`` (pixel centres at +0.5) of these intrinsics."""
        return Camera(
            width_px=width_px,
            height_px=height_px,
            fx_px=float(self.fx),
            fy_px=float(self.fy),
            cx_px=float(self.cx) + 0.5,
            cy_px=float(self.cy) + 0.5,
            world_from_camera=base_from_camera,
        )


def read_list(path: Path, columns: int) -> list[tuple[float, ...] | tuple[Any, ...]]:
    """The lines of a TUM list file: ``columns`` fields each (timestamps as floats, names as str)."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise RecordingError("no such file: not a TUM RGB-D folder", path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingError(f"cannot read: {exc}", path=path) from exc
    rows: list[tuple[Any, ...]] = []
    for number, line in enumerate(lines, start=1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        fields = text.replace(",", " ").split()
        if len(fields) < columns:
            raise RecordingError(f"line {number}: expected {columns} fields, got {line!r}", path=path)
        row: list[Any] = []
        for k, f in enumerate(fields[:columns]):
            if k % 2 == 0:
                try:
                    t = float(f)
                except ValueError:
                    raise RecordingError(f"line {number}: {f!r} is not a timestamp", path=path) from None
                if not math.isfinite(t):
                    raise RecordingError(f"line {number}: timestamp {f!r} is not finite", path=path)
                row.append(t)
            else:
                row.append(f)
        rows.append(tuple(row))
    return rows


def associate(rgb_s: np.ndarray, depth_s: np.ndarray, max_dt_s: float) -> list[tuple[int, int]]:
    """One-to-one pairs (colour index, depth index) of timestamps (n,) and (m,) seconds within ``max_dt_s``,
    the closest pairs first (ties: lower colour, then depth index), sorted by colour index.
    """
    a, b = np.asarray(rgb_s, dtype=np.float64), np.asarray(depth_s, dtype=np.float64)
    if a.size == 0 or b.size == 0:
        return []
    order = np.argsort(b, kind="stable")
    sorted_b = b[order]
    candidates: list[tuple[float, int, int]] = []
    for i, t in enumerate(a):  # only depth frames within the window can pair, found by bisection
        lo = np.searchsorted(sorted_b, t - max_dt_s, side="left")
        hi = np.searchsorted(sorted_b, t + max_dt_s, side="right")
        for k in range(int(lo), int(hi)):
            candidates.append((abs(float(sorted_b[k]) - float(t)), i, int(order[k])))
    candidates.sort()
    used_a: set[int] = set()
    used_b: set[int] = set()
    pairs = []
    for _, i, j in candidates:
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            pairs.append((i, j))
    return sorted(pairs)


def _pairs(src: Path, associations: Path | None, max_dt_s: float) -> tuple[list[tuple[float, str, str]], int, str]:
    """(t_rgb, rgb file, depth file) pairs, the colour frames left out, and how the pairs were made."""
    if associations is not None:
        rows = read_list(associations, 4)
        return [(float(r[0]), str(r[1]), str(r[3])) for r in rows], 0, f"associations file {associations}"
    rgb = read_list(src / "rgb.txt", 2)
    depth = read_list(src / "depth.txt", 2)
    pairs = associate(np.array([r[0] for r in rgb]), np.array([r[0] for r in depth]), max_dt_s)
    out = [(float(rgb[i][0]), str(rgb[i][1]), str(depth[j][1])) for i, j in pairs]
    return out, len(rgb) - len(out), f"nearest timestamps within {max_dt_s} s"


def _read(cv2: ModuleType, path: Path, frame: int, *, depth: bool) -> np.ndarray:
    if not path.is_file():
        raise RecordingError("no such file", path=path, frame=frame)
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise RecordingError("does not decode as an image", path=path, frame=frame)
    if depth:
        if image.ndim != 2 or image.dtype != np.uint16:
            raise RecordingError(
                f"expected a 16-bit single-channel depth PNG, got {image.dtype} with shape {image.shape}",
                path=path,
                frame=frame,
            )
        return np.asarray(image)
    if image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise RecordingError(f"expected an 8-bit colour image, got {image.dtype} {image.shape}", path=path, frame=frame)
    if image.ndim == 2:
        return np.asarray(cv2.cvtColor(image, cv2.COLOR_GRAY2RGB))
    code = {3: cv2.COLOR_BGR2RGB, 4: cv2.COLOR_BGRA2RGB}.get(image.shape[2])
    if code is None:
        raise RecordingError(f"expected 1, 3 or 4 channels, got {image.shape[2]}", path=path, frame=frame)
    return np.asarray(cv2.cvtColor(image, code))


def _frames(src: Path, pairs: list[tuple[float, str, str]]) -> Iterator[tuple[int, float, np.ndarray, np.ndarray]]:
    cv2 = cv2_module()
    for i, (t, rgb_name, depth_name) in enumerate(pairs):
        yield i, t, _read(cv2, src / rgb_name, i, depth=False), _read(cv2, src / depth_name, i, depth=True)


def import_tum(
    src: str | Path,
    out: str | Path,
    *,
    intrinsics: Intrinsics,
    base_from_camera: np.ndarray | None = None,
    associations: str | Path | None = None,
    max_dt_s: float = DEFAULT_MAX_DT_S,
    depth_factor: float = TUM_DEPTH_FACTOR,
    png_compression: int = 3,
) -> ImportSummary:
    """Convert the TUM folder ``src`` into the recording folder ``out`` (module docstring); frames are read and
    written one at a time. Errors name the file and the frame (the output's index).
    """
    src = Path(src)
    if not src.is_dir():
        raise RecordingError("no such folder", path=src)
    if not (math.isfinite(max_dt_s) and max_dt_s > 0):
        raise ConfigError(f"max_dt_s must be > 0 seconds, got {max_dt_s!r}", key="max_dt_s")
    if not (math.isfinite(depth_factor) and depth_factor > 0):
        raise ConfigError(f"depth_factor must be > 0 units per metre, got {depth_factor!r}", key="depth_factor")
    pairs, unpaired, how = _pairs(src, Path(associations) if associations is not None else None, max_dt_s)
    if not pairs:
        raise RecordingError(f"no colour frame has a depth frame ({how})", path=src)
    times = np.array([p[0] for p in pairs])
    bad = np.flatnonzero(np.diff(times) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise RecordingError(f"colour timestamps not increasing: {times[k - 1]} then {times[k]}", path=src, frame=k)
    extrinsics = base_from_camera if base_from_camera is not None else identity_extrinsics(str(src))
    provenance = {
        "importer": "viewil_capture.tum",
        "source": str(src.resolve()),
        "pairing": how,
        "unpaired_rgb_frames": unpaired,
        "depth_factor": depth_factor,
        "intrinsics_opencv": {"fx": intrinsics.fx, "fy": intrinsics.fy, "cx": intrinsics.cx, "cy": intrinsics.cy},
        "extrinsics": "given" if base_from_camera is not None else "identity (not calibrated)",
        "t0_s": float(times[0]),
    }
    writer: RecordingWriter | None = None
    shape: tuple[int, int] | None = None
    for i, t, rgb, raw in _frames(src, pairs):
        if shape is None:
            shape = rgb.shape[:2]
            camera = intrinsics.camera(shape[1], shape[0], extrinsics)
            writer = RecordingWriter(
                path=Path(out),
                camera=camera,
                depth_scale_m=1.0 / depth_factor,
                provenance=provenance,
                png_compression=png_compression,
            )
        if rgb.shape[:2] != shape or raw.shape != shape:
            raise RecordingError(
                f"colour {rgb.shape[1]} x {rgb.shape[0]} and depth {raw.shape[1]} x {raw.shape[0]} differ from "
                f"the first frame's {shape[1]} x {shape[0]}",
                path=src / pairs[i][1],
                frame=i,
            )
        depth_m = raw.astype(np.float64) / depth_factor
        depth_m[raw == 0] = np.nan
        assert writer is not None
        writer.write(t - times[0], rgb, depth_m)
    assert writer is not None and shape is not None
    writer.close()
    notes: tuple[str, ...] = ()
    if unpaired:
        notes = (f"{unpaired} colour frames had no depth frame within {max_dt_s} s",)
        warnings.warn(f"{src}: {notes[0]}; they were left out", CaptureWarning, stacklevel=2)
    return ImportSummary(
        path=Path(out), n_frames=len(pairs), width_px=shape[1], height_px=shape[0], dropped=unpaired, notes=notes
    )
