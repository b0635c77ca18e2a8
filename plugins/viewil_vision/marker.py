"""``marker``: the demonstrator's hand found by the colour of a glove or wristband it wears.

The glove's pixels are those inside ``hsv_ranges`` (``viewil_vision.hsv``: OpenCV HSV scale, hue wraps when
h_min > h_max); the hand is the most confident blob of at least ``min_area_px`` pixels (pieces within
``merge_gap_px`` of each other, e.g. a glove crossed by a thin object, form one blob). The default colour is a
saturated green (hue 40-85), away from the built-in palette's red, orange, yellow, blue and purple and from skin.

The wrist pixel, by ``wrist_rule``:

- ``"centroid"`` (default): the blob's centroid. Right for a wristband, and for a compact glove whose centre is
  within a few centimetres of the wrist.
- ``"arm-end"``: for a glove seen with its arm, which enters the picture from a border. The blob's principal axis
  (of its pixel coordinates) has two ends; the one whose extreme pixel is nearer an image border is the arm's side,
  and the wrist is the centroid of the blob's pixels in the last ``wrist_band`` fraction of its length at that end.

The score is the blob's (``viewil_vision.hsv``). ``contact`` is always False: contact is decided later, from the
hand and object positions in 3-D, not from the colour of a glove.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field, field_validator

from view_core.interfaces import HandDetection, HandDetector
from view_core.params import Params
from viewil_vision.hsv import Blob, HsvRange, blobs, check_range, check_rgb, cv2_module, hsv_image, match

__all__ = ["MarkerHandDetector", "MarkerParams", "wrist_pixel"]

DEFAULT_GLOVE: tuple[HsvRange, ...] = ((40, 90, 60, 85, 255, 255),)


class MarkerParams(Params):
    """``MarkerHandDetector``'s parameters."""

    hsv_ranges: tuple[HsvRange, ...] = Field(
        DEFAULT_GLOVE,
        min_length=1,
        description="the glove's colour: (h_min, s_min, v_min, h_max, s_max, v_max) ranges, OpenCV HSV "
        "(H 0-179, S and V 0-255); h_min > h_max wraps through red",
    )
    min_area_px: int = Field(60, ge=1, le=10_000_000, description="smallest glove blob that is a hand, pixels")
    speckle_px: int = Field(4, ge=1, le=10_000, description="matching components under this many pixels are noise")
    merge_gap_px: int = Field(12, ge=0, le=1000, description="pieces this close (pixels) form one blob")
    wrist_rule: Literal["centroid", "arm-end"] = Field("centroid", description="where the wrist is on the blob")
    wrist_band: float = Field(0.15, gt=0.0, le=1.0, description="arm-end: fraction of the blob's length averaged")

    @field_validator("hsv_ranges", mode="before")
    @classmethod
    def _ranges(cls, value: Any) -> Any:
        if isinstance(value, list | tuple):
            value = tuple(tuple(r) if isinstance(r, list) else r for r in value)
            for r in value:
                problem = check_range(r)
                if problem:
                    raise ValueError(problem)
        return value


def wrist_pixel(blob: Blob, rule: str, band: float) -> np.ndarray:
    """(2,) (u, v) the wrist on ``blob`` by ``rule`` (module docstring)."""
    if rule == "centroid":
        return blob.centroid_px.copy()
    rows, cols = np.nonzero(blob.mask)
    pts = np.stack([cols + 0.5, rows + 0.5], axis=1)
    centre = pts.mean(axis=0)
    if pts.shape[0] < 2:
        return centre
    cov = np.cov((pts - centre).T)
    axis = np.linalg.eigh(cov)[1][:, -1]
    s = (pts - centre) @ axis
    h, w = blob.mask.shape
    ends = []
    for sign in (-1.0, 1.0):
        tip = pts[int(np.argmax(sign * s))]
        border = min(tip[0], w - tip[0], tip[1], h - tip[1])
        ends.append((border, sign))
    ends.sort(key=lambda e: (e[0], e[1]))
    sign = ends[0][1]
    along = sign * s
    cut = along.max() - band * (along.max() - along.min())
    return np.asarray(pts[along >= cut].mean(axis=0), dtype=np.float64)


class MarkerHandDetector(HandDetector):
    """The hand of a demonstrator in a coloured glove or wristband (module docstring)."""

    Params: ClassVar[type[MarkerParams]] = MarkerParams
    params: MarkerParams

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        cv2_module()  # fail at construction, with the extra to install, when opencv is missing

    def detect(self, rgb: np.ndarray) -> HandDetection | None:
        """rgb: (H, W, 3) uint8 -> the glove's blob as a HandDetection (contact False), or None."""
        image = check_rgb(type(self).__name__, rgb)
        p = self.params
        mask = match(hsv_image(image), p.hsv_ranges)
        found = blobs(
            mask, min_area_px=p.min_area_px, speckle_px=p.speckle_px, merge_gap_px=p.merge_gap_px, max_blobs=1
        )
        if not found:
            return None
        blob = found[0]
        return HandDetection(
            box_px=blob.box_px,
            wrist_px=wrist_pixel(blob, p.wrist_rule, p.wrist_band),
            contact=False,
            score=blob.score,
        )
