"""``viewil palette pick``: an object's HSV range from pixels a user picked, merged into a palette file.

Pixels come from a mask (a PNG the size of the frame, non-zero where the object is) or from points (u, v) with a
square of ``radius_px`` around each. Their HSV values (OpenCV's 8-bit scale: H 0-179, S and V 0-255, as the
``color`` detector reads them) give the range:

- hue is circular: the range is the shortest arc that holds the picked hues (the complement of the widest gap
  between them), so a red picked on both sides of 0 gives a wrapping range such as (174, ..., 5, ...);
- ``trim`` drops that fraction of the pixels at each end of each channel (along the arc for hue) first, so a
  mask's anti-aliased rim or a stray highlight does not stretch the range;
- the bounds then widen by ``margin`` (h, s, v), clipped to the scale; an arc that would cover every hue becomes
  0-179.

Saturation near 0 (grey, white, black) has no stable hue: a pick whose median saturation is below
``MIN_SATURATION`` is refused, since such a range would match the table and the walls.

The palette file is the ``color`` detector's (``viewil-palette`` JSON); picking replaces the object's ranges
(``append``: adds one). The merged file is checked by constructing the registry's ``color`` detector on it (so two
objects whose ranges overlap are refused, exactly as the detector would refuse them) before it replaces the old
one, atomically.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from view_core.errors import ConfigError, ShapeError
from view_core.registry import Registry

__all__ = [
    "HsvRange",
    "picked_pixels",
    "pick_hsv",
    "merged_palette",
    "merge_palette",
    "MIN_SATURATION",
    "DEFAULT_MARGIN",
]

HsvRange = tuple[int, int, int, int, int, int]
#: picks greyer than this (median S) have no usable hue
MIN_SATURATION = 40
#: widening of the picked range: hue, saturation, value (OpenCV units)
DEFAULT_MARGIN = (4, 40, 40)
PALETTE_FORMAT = "viewil-palette"
PALETTE_VERSION = 1


def picked_pixels(
    rgb: np.ndarray,
    *,
    mask: np.ndarray | None = None,
    points: Sequence[tuple[float, float]] | None = None,
    radius_px: int = 2,
) -> np.ndarray:
    """(N, 3) uint8 RGB of the picked pixels of ``rgb`` (H, W, 3): ``mask`` (H, W) non-zero, or the
    (2 radius_px + 1)^2 squares around ``points`` (u, v) pixel coordinates (clipped to the image).
    """
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ShapeError(f"picked_pixels: rgb expected (H, W, 3) uint8, got {img.shape} {img.dtype}")
    h, w = img.shape[:2]
    if (mask is None) == (points is None):
        raise ConfigError("give a mask or points, not both and not neither")
    if mask is not None:
        m = np.asarray(mask)
        if m.ndim == 3:
            m = np.asarray(m.any(axis=2))
        if m.shape != (h, w):
            raise ShapeError(f"mask: expected {w} x {h} pixels (the frame's), got {m.shape[1]} x {m.shape[0]}")
        sel = m != 0
    else:
        assert points is not None
        sel = np.zeros((h, w), dtype=bool)
        for u, v in points:
            col, row = int(np.floor(u)), int(np.floor(v))
            if not (0 <= col < w and 0 <= row < h):
                raise ShapeError(f"point ({u}, {v}) lies outside the {w} x {h} frame")
            sel[max(0, row - radius_px) : row + radius_px + 1, max(0, col - radius_px) : col + radius_px + 1] = True
    if not sel.any():
        raise ConfigError("the mask selects no pixel")
    return np.asarray(img[sel])


def _hue_arc(h: np.ndarray) -> tuple[int, np.ndarray]:
    """The start of the shortest arc holding hues ``h`` (N,) and each hue's offset along it (0..179)."""
    hues = np.unique(h.astype(np.int64))
    if hues.size == 1:
        return int(hues[0]), np.zeros(h.shape[0], dtype=np.int64)
    gaps = np.diff(np.concatenate([hues, [hues[0] + 180]]))
    widest = int(np.argmax(gaps))
    start = int(hues[(widest + 1) % hues.size])
    return start, (h.astype(np.int64) - start) % 180


def pick_hsv(pixels_rgb: np.ndarray, *, margin: tuple[int, int, int] = DEFAULT_MARGIN, trim: float = 0.01) -> HsvRange:
    """The HSV range (h_min, s_min, v_min, h_max, s_max, v_max) of ``pixels_rgb`` (N, 3) uint8 (module docstring)."""
    import cv2

    px = np.asarray(pixels_rgb, dtype=np.uint8).reshape(-1, 1, 3)
    if px.shape[0] == 0:
        raise ConfigError("no pixels were picked")
    if not 0.0 <= trim < 0.5:
        raise ConfigError(f"trim: expected 0 <= trim < 0.5, got {trim}", key="trim")
    if any(m < 0 for m in margin):
        raise ConfigError(f"margin: expected three values >= 0, got {margin}", key="margin")
    hsv = np.asarray(cv2.cvtColor(px, cv2.COLOR_RGB2HSV)).reshape(-1, 3).astype(np.int64)
    if float(np.median(hsv[:, 1])) < MIN_SATURATION:
        raise ConfigError(
            f"the picked pixels are grey (median saturation {float(np.median(hsv[:, 1])):.0f} < {MIN_SATURATION}): "
            "their hue is not stable enough for a colour range; pick the object's coloured part"
        )
    q = (100 * trim, 100 * (1 - trim))
    start, offsets = _hue_arc(hsv[:, 0])
    lo_off, hi_off = (int(v) for v in np.percentile(offsets, q, method="nearest"))
    mh, ms, mv = margin
    if hi_off - lo_off + 2 * mh >= 179:
        h_min, h_max = 0, 179
    else:
        h_min, h_max = (start + lo_off - mh) % 180, (start + hi_off + mh) % 180
    s_lo, s_hi = (int(v) for v in np.percentile(hsv[:, 1], q, method="nearest"))
    v_lo, v_hi = (int(v) for v in np.percentile(hsv[:, 2], q, method="nearest"))
    return (
        int(h_min),
        max(0, s_lo - ms),
        max(0, v_lo - mv),
        int(h_max),
        min(255, s_hi + ms),
        min(255, v_hi + mv),
    )


def _read_palette(path: Path) -> dict[str, Any]:
    if not path.exists():
        return {"format": PALETTE_FORMAT, "version": PALETTE_VERSION, "objects": {}}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read the palette: {exc}", source=str(path)) from exc
    if not isinstance(data, dict) or not isinstance(data.get("objects"), dict):
        raise ConfigError(f"{path}: not a viewil-palette file (no objects table)", source=str(path))
    return data


def merged_palette(path: str | Path, name: str, hsv_range: HsvRange, *, append: bool = False) -> dict[str, Any]:
    """The palette at ``path`` (empty when absent) with object ``name``'s ranges set to ``hsv_range`` (``append``:
    extended by it). Nothing is written or checked: ``merge_palette`` does both.
    """
    p = Path(path)
    if p.suffix.lower() != ".json":
        raise ConfigError(f"{p}: palette pick writes JSON palettes (.json), got {p.suffix!r}", source=str(p))
    if not name.strip():
        raise ConfigError("the object name must not be empty", key="object")
    data = _read_palette(p)
    objects = data["objects"]
    ranges = list(objects.get(name, {}).get("hsv", [])) if append else []
    ranges.append([int(v) for v in hsv_range])
    objects[name] = {"hsv": ranges}
    data.setdefault("format", PALETTE_FORMAT)
    data.setdefault("version", PALETTE_VERSION)
    return data


def merge_palette(
    path: str | Path, name: str, hsv_range: HsvRange, *, append: bool = False, registry: Registry | None = None
) -> dict[str, Any]:
    """Set (or, with ``append``, extend) object ``name``'s ranges in the palette at ``path`` (created when absent;
    JSON only), checked by the ``color`` detector before the file is replaced. Returns the palette written.
    """
    p = Path(path)
    data = merged_palette(p, name, hsv_range, append=append)
    tmp = p.with_name(p.name + ".tmp.json")
    tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    try:  # the color detector reads and checks the palette (ranges, overlaps) when it is constructed
        (registry or Registry()).create("object_detectors", "color", palette_path=str(tmp))
    except ConfigError as exc:
        tmp.unlink()
        raise ConfigError(str(exc).replace(str(tmp), str(p)), source=str(p), key=exc.key) from None
    except BaseException:
        tmp.unlink()
        raise
    os.replace(tmp, p)
    return data
