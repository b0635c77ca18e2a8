"""``color``: objects found by their colour, from a palette (``viewil_vision.palette``).

For each palette name, the pixels inside its HSV ranges form blobs (``viewil_vision.hsv``: 8-connected components,
speckle dropped, pieces within ``merge_gap_px`` merged, so an object a hand cuts in two stays one); the
``max_per_name`` most confident blobs of at least ``min_area_px`` pixels are detections, each with its box, mask,
centroid and score. All detections are returned most confident first (ties: palette order). Without
``palette_path`` the built-in ``DEFAULT_PALETTE`` (the simulated red cup and four distractor colours) is used.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from view_core.interfaces import ObjectDetection, ObjectDetector
from view_core.params import Params
from viewil_vision.hsv import blobs, check_rgb, cv2_module, hsv_image, match
from viewil_vision.palette import DEFAULT_PALETTE, Palette, load_palette

__all__ = ["ColorObjectDetector", "ColorParams"]


class ColorParams(Params):
    """``ColorObjectDetector``'s parameters."""

    palette_path: str | None = Field(
        None, description="palette file (.json or .toml: name -> HSV ranges); None: the built-in palette"
    )
    min_area_px: int = Field(30, ge=1, le=10_000_000, description="smallest blob that is an object, pixels")
    speckle_px: int = Field(4, ge=1, le=10_000, description="matching components under this many pixels are noise")
    merge_gap_px: int = Field(12, ge=0, le=1000, description="pieces this close (pixels) form one object")
    max_per_name: int = Field(1, ge=1, le=64, description="most detections per palette name")


class ColorObjectDetector(ObjectDetector):
    """Objects by colour (module docstring). The palette file is read and checked at construction."""

    Params: ClassVar[type[ColorParams]] = ColorParams
    params: ColorParams

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        cv2_module()  # fail at construction, with the extra to install, when opencv is missing
        path = self.params.palette_path
        self.palette: Palette = dict(DEFAULT_PALETTE) if path is None else load_palette(path)

    def detect(self, rgb: np.ndarray) -> list[ObjectDetection]:
        """rgb: (H, W, 3) uint8 -> detections (tag = palette name, box, mask, centroid), most confident first."""
        image = check_rgb(type(self).__name__, rgb)
        p = self.params
        hsv = hsv_image(image)
        out: list[tuple[float, int, ObjectDetection]] = []
        for order, (name, ranges) in enumerate(self.palette.items()):
            found = blobs(
                match(hsv, ranges),
                min_area_px=p.min_area_px,
                speckle_px=p.speckle_px,
                merge_gap_px=p.merge_gap_px,
                max_blobs=p.max_per_name,
            )
            for b in found:
                det = ObjectDetection(tag=name, box_px=b.box_px, score=b.score, mask=b.mask, centroid_px=b.centroid_px)
                out.append((b.score, order, det))
        out.sort(key=lambda e: (-e[0], e[1]))
        return [d for _, _, d in out]
