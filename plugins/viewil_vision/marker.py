"""``marker``: the demonstrator's hand found by the colour of a glove or wristband it wears.

The glove's pixels are those inside ``hsv_ranges`` (``viewil_vision.hsv``: OpenCV HSV scale, hue wraps when
h_min > h_max); the hand is the most confident blob of at least ``min_area_px`` pixels (pieces within
``merge_gap_px`` of each other, e.g. a glove crossed by a thin object, form one blob). The default colours are a
saturated green glove (hue 40-85) with a cyan palm patch (hue 87-98, ``palm_hsv_ranges``), away from the built-in
palette's red, orange, yellow, blue and purple and from skin.

The wrist pixel, by ``wrist_rule``:

- ``"palm"`` (default): the centre of the box of the blob's palm-patch pixels (those inside ``palm_hsv_ranges``,
  pieces of ``speckle_px`` or more), when there are at least ``min_palm_px``; else the blob's centroid. The box,
  not the centroid: an object held in front of the palm hides part of the patch, but its outer edges (the top, and
  the side away from the fingers) stay in view, so the box's centre stays on the palm's centre where the visible
  pixels' centroid would move away from the object. A glove without a patch gets the centroid.
- ``"centroid"``: the blob's centroid. Right for a wristband, and for a compact glove whose centre is
  within a few centimetres of the wrist; a glove's fingers pull it towards them (~2 cm for the simulated hand).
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

DEFAULT_PALM: tuple[HsvRange, ...] = ((87, 90, 60, 98, 255, 255),)
DEFAULT_GLOVE: tuple[HsvRange, ...] = ((40, 90, 60, 85, 255, 255), *DEFAULT_PALM)


class MarkerParams(Params):
    """``MarkerHandDetector``'s parameters."""

    hsv_ranges: tuple[HsvRange, ...] = Field(
        DEFAULT_GLOVE,
        min_length=1,
        description="the glove's colour: (h_min, s_min, v_min, h_max, s_max, v_max) ranges, OpenCV HSV "
        "(H 0-179, S and V 0-255); h_min > h_max wraps through red",
    )
    palm_hsv_ranges: tuple[HsvRange, ...] = Field(
        DEFAULT_PALM, description="the palm patch's colour (wrist_rule 'palm'); a glove without one: the centroid"
    )
    min_palm_px: int = Field(20, ge=1, le=10_000_000, description="fewest palm-patch pixels the palm rule uses")
    min_area_px: int = Field(60, ge=1, le=10_000_000, description="smallest glove blob that is a hand, pixels")
    speckle_px: int = Field(4, ge=1, le=10_000, description="matching components under this many pixels are noise")
    merge_gap_px: int = Field(12, ge=0, le=1000, description="pieces this close (pixels) form one blob")
    wrist_rule: Literal["palm", "centroid", "arm-end"] = Field("palm", description="where the wrist is on the blob")
    wrist_band: float = Field(0.15, gt=0.0, le=1.0, description="arm-end: fraction of the blob's length averaged")

    @field_validator("hsv_ranges", "palm_hsv_ranges", mode="before")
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

    def _palm_centre(self, hsv: np.ndarray, blob: Blob) -> np.ndarray | None:
        """(2,) the centre of the box of the blob's palm-patch pixels, or None with under ``min_palm_px``."""
        p = self.params
        x0, y0, x1, y1 = (int(v) for v in blob.box_px)
        palm = match(hsv[y0:y1, x0:x1], p.palm_hsv_ranges) & blob.mask[y0:y1, x0:x1]
        whole = max(x1 - x0, y1 - y0)  # every piece inside the hand's box is one palm
        found = blobs(palm, min_area_px=p.min_palm_px, speckle_px=p.speckle_px, merge_gap_px=whole, max_blobs=1)
        if not found:
            return None
        b = found[0].box_px
        return np.array([x0 + (b[0] + b[2]) / 2.0, y0 + (b[1] + b[3]) / 2.0])

    def detect(self, rgb: np.ndarray) -> HandDetection | None:
        """rgb: (H, W, 3) uint8 -> the glove's blob as a HandDetection (contact False), or None."""
        image = check_rgb(type(self).__name__, rgb)
        p = self.params
        hsv = hsv_image(image)
        mask = match(hsv, p.hsv_ranges)
        found = blobs(
            mask, min_area_px=p.min_area_px, speckle_px=p.speckle_px, merge_gap_px=p.merge_gap_px, max_blobs=1
        )
        if not found:
            return None
        blob = found[0]
        wrist = None
        if p.wrist_rule == "palm":
            wrist = self._palm_centre(hsv, blob)
        if wrist is None:
            wrist = wrist_pixel(blob, "centroid" if p.wrist_rule == "palm" else p.wrist_rule, p.wrist_band)
        return HandDetection(
            box_px=blob.box_px,
            wrist_px=wrist,
            contact=False,
            score=blob.score,
        )
