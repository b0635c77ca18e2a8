"""Colour segmentation shared by the ``marker`` hand detector and the ``color`` object detector.

HSV is OpenCV's 8-bit scale: hue 0-179 (degrees / 2), saturation and value 0-255. A range is six integers
``(h_min, s_min, v_min, h_max, s_max, v_max)``, bounds included; ``h_min > h_max`` wraps through red (170-179
and 0-8 is ``(170, ..., 8, ...)``). A colour may have several ranges: a pixel matching any of them matches.

Blobs: the matching pixels' 8-connected components, those under ``speckle_px`` pixels dropped as noise; the
largest component seeds a blob and every component whose box lies within ``merge_gap_px`` of the blob's box joins
it (repeatedly), so an object cut in two by a hand in front of it stays one blob. Boxes are pixel edges:
``(x0, y0, x1, y1)`` with column x0 the first and x1 - 1 the last the blob covers, so a blob of the whole image is
``(0, 0, W, H)``. Centroids are pixel centres: pixel (column u, row v) has its centre at (u + 0.5, v + 0.5).

A blob's score is ``fill * area / (area + min_area_px)``: fill is the blob's area over its box's area (a compact
shape scores high, scattered pixels low) and the second factor grows from 1/2 at the minimum area towards 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from view_core.errors import ShapeError

__all__ = ["HsvRange", "Blob", "check_range", "cv2_module", "match", "blobs", "check_rgb"]

#: (h_min, s_min, v_min, h_max, s_max, v_max), OpenCV's 8-bit HSV scale
HsvRange = tuple[int, int, int, int, int, int]
_LIMITS = (179, 255, 255)


def cv2_module() -> ModuleType:
    """OpenCV, imported on first use, with the extra to install when it is missing."""
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - opencv comes with the vision and all extras
        raise ImportError("opencv is needed by the viewil_vision detectors: pip install 'viewil[vision]'") from exc
    return cv2


def check_range(value: Any) -> str | None:
    """What is wrong with ``value`` as an HSV range, or None when it is one."""
    if not isinstance(value, tuple | list) or len(value) != 6:
        return f"expected six integers (h_min, s_min, v_min, h_max, s_max, v_max), got {value!r}"
    if any(isinstance(v, bool) or not isinstance(v, int) for v in value):
        return f"expected integers, got {list(value)!r}"
    for k, name in enumerate(("h", "s", "v")):
        lo, hi = value[k], value[k + 3]
        if not (0 <= lo <= _LIMITS[k] and 0 <= hi <= _LIMITS[k]):
            return f"{name} bounds must lie in 0-{_LIMITS[k]}, got {lo} and {hi}"
        if name != "h" and lo > hi:
            return f"{name}_min {lo} > {name}_max {hi} (only hue wraps)"
    return None


def check_rgb(owner: str, rgb: Any) -> np.ndarray:
    """``rgb`` as an (H, W, 3) uint8 array, or ShapeError."""
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
        raise ShapeError(f"{owner}.detect: rgb expected (H, W, 3) uint8, got {a.shape} {a.dtype}")
    return a


def hsv_image(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (H, W, 3) uint8 HSV on OpenCV's scale."""
    cv2 = cv2_module()
    return np.asarray(cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV))


def match(hsv: np.ndarray, ranges: tuple[HsvRange, ...]) -> np.ndarray:
    """(H, W) bool: the pixels of ``hsv`` inside any of ``ranges``."""
    cv2 = cv2_module()
    out = np.zeros(hsv.shape[:2], dtype=np.uint8)
    for h0, s0, v0, h1, s1, v1 in ranges:
        spans = [(h0, h1)] if h0 <= h1 else [(h0, 179), (0, h1)]
        for a, b in spans:
            out |= np.asarray(cv2.inRange(hsv, np.array([a, s0, v0]), np.array([b, s1, v1])))
    return out.astype(bool)


@dataclass(frozen=True)
class Blob:
    """mask: (H, W) bool; box_px: (4,) float64 x0, y0, x1, y1 (pixel edges); centroid_px: (2,) (u, v);
    area_px: pixel count; score: in [0, 1] (module docstring).
    """

    mask: np.ndarray
    box_px: np.ndarray
    centroid_px: np.ndarray
    area_px: int
    score: float


def _gap(a: np.ndarray, b: np.ndarray) -> float:
    """Chebyshev gap between two edge boxes (0 when they touch or overlap)."""
    return float(max(0.0, a[0] - b[2], b[0] - a[2], a[1] - b[3], b[1] - a[3]))


def blobs(mask: np.ndarray, *, min_area_px: int, speckle_px: int, merge_gap_px: int, max_blobs: int) -> list[Blob]:
    """The ``max_blobs`` largest blobs of ``mask`` with at least ``min_area_px`` pixels, most confident first."""
    cv2 = cv2_module()
    m = mask.astype(np.uint8)
    ox, oy, ow, oh = (int(v) for v in cv2.boundingRect(m))  # label only the part of the image that matched
    if ow == 0 or oh == 0:
        return []
    n, crop_labels, stats, _ = cv2.connectedComponentsWithStats(m[oy : oy + oh, ox : ox + ow], connectivity=8)
    comps = []
    for i in range(1, int(n)):
        x, y, w, h, area = (int(v) for v in stats[i])
        if area >= speckle_px:
            comps.append((area, i, np.array([x + ox, y + oy, x + ox + w, y + oy + h], dtype=np.float64)))
    comps.sort(key=lambda c: (-c[0], c[1]))
    found: list[Blob] = []
    while comps and len(found) < max_blobs:
        area, first, box = comps.pop(0)
        members = [first]
        grown = True
        while grown:
            grown = False
            for c in list(comps):
                if _gap(box, c[2]) <= merge_gap_px:
                    comps.remove(c)
                    members.append(c[1])
                    area += c[0]
                    box = np.concatenate([np.minimum(box[:2], c[2][:2]), np.maximum(box[2:], c[2][2:])])
                    grown = True
        if area < min_area_px:
            continue
        x0, y0, x1, y1 = (int(v) for v in box)
        window = np.isin(crop_labels[y0 - oy : y1 - oy, x0 - ox : x1 - ox], members)
        full = np.zeros(mask.shape, dtype=bool)
        full[y0:y1, x0:x1] = window
        rows, cols = np.nonzero(window)
        centroid = np.array([cols.mean() + x0 + 0.5, rows.mean() + y0 + 0.5])
        fill = area / float((x1 - x0) * (y1 - y0))
        score = float(np.clip(fill * area / (area + min_area_px), 0.0, 1.0))
        found.append(Blob(mask=full, box_px=box, centroid_px=centroid, area_px=int(area), score=score))
    found.sort(key=lambda b: -b.score)
    return found
