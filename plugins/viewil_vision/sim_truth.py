"""``sim-truth``: the hand and the objects read from a simulated recording's segmentation, for ablations.

A simulated recording made with ``labels`` (``viewil demo record --labels``; a campaign trial's own recording
always) carries, besides colour and depth, the simulator's label image of every frame (``view_core.recording``:
ids named by ``segmentation_labels``). These detectors read it instead of the image, so that an ablation can tell
the errors of detection from those of the rest of prior extraction. They are simulator truth, not a method: a
camera gives no segmentation, and on a frame without one they raise.

- ``SimTruthHandDetector`` (entry point ``sim-truth``, group ``viewil.hand_detectors``): the hand is the pixels
  labelled ``hand`` or ``hand_palm`` (glove and fingers; the sleeve is unlabelled); its box their bounding box; the
  wrist pixel the centre of the ``hand_palm`` pixels' bounding box (the palm's centre is the simulated wrist), or of
  the hand's box where no palm pixel is seen; score 1.0; None with fewer than ``min_area_px`` hand pixels. The box
  centre rather than the pixels' centroid: a held object hides the middle of the palm, not its outline, and pulls
  the centroid of what stays visible off the centre (in ``viewil demo record --task move --clutter 4 --seed 0`` at
  640 x 480, against the true wrist projected: box centre median 1.1 px, at most 2.0; centroid median 5.7, up to
  10.6).
- ``SimTruthObjectDetector`` (entry point ``sim-truth``, group ``viewil.object_detectors``): one detection per label
  id other than the hand's with at least ``min_area_px`` pixels in view: tag its name, its mask, box and centroid,
  score 1.0; ordered by pixel count, most first (ties: the lower id), standing in for "most confident first".
  Objects that share a name (two orange distractors) have their own ids, so each is its own detection.

Boxes are pixel edges and centroids pixel centres, as ``viewil_vision.hsv``'s. ``contact`` is always False, as the
other hand detectors': contact is decided from 3-D proximity and motion. ``detect(rgb)`` raises: an RGB image alone
holds no segmentation; prior extraction calls ``detect_frame(frame)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar

import numpy as np
from pydantic import Field

from view_core.errors import ConfigError, ShapeError
from view_core.interfaces import HandDetection, HandDetector, ObjectDetection, ObjectDetector
from view_core.params import Params
from view_core.recording import HAND_LABEL, HAND_PALM_LABEL, Frame

__all__ = ["SimTruthHandDetector", "SimTruthObjectDetector", "SimTruthParams"]

_HAND_NAMES = (HAND_LABEL, HAND_PALM_LABEL)


class SimTruthParams(Params):
    """The ``sim-truth`` detectors' parameters."""

    min_area_px: int = Field(
        1, ge=1, le=10_000_000, description="fewest labelled pixels in view for a hand or an object to be detected"
    )


def _no_rgb(owner: str) -> ConfigError:
    return ConfigError(
        f"{owner}.detect: sim-truth reads the simulator's segmentation, which an RGB image does not carry; call "
        "detect_frame(frame) with a frame of a simulated recording made with viewil demo record --labels, as prior "
        "extraction does"
    )


def _label_image(owner: str, frame: Frame) -> tuple[np.ndarray, Mapping[int, str]]:
    """The frame's (H, W) label ids and their names, or an error saying that only simulated recordings have them."""
    seg = frame.segmentation
    if seg is None:
        raise ConfigError(
            f"{owner}: frame {frame.index} has no segmentation: sim-truth reads the simulator's label image, a "
            "stream only a simulated recording made with viewil demo record --labels carries; record it again "
            "with --labels, or use an image detector (marker, color)"
        )
    ids = np.asarray(seg)
    if ids.ndim != 2 or not np.issubdtype(ids.dtype, np.integer) or (ids.size and int(ids.min()) < 0):
        raise ShapeError(f"{owner}: segmentation expected (H, W) ids >= 0, got {ids.shape} {ids.dtype}")
    return ids, frame.segmentation_labels


def _box_and_centroid(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(4,) x0, y0, x1, y1 pixel edges and (2,) (u, v) centroid of pixel centres of a non-empty (H, W) bool mask."""
    rows, cols = np.nonzero(mask)
    box = np.array([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1], dtype=np.float64)
    return box, np.array([cols.mean() + 0.5, rows.mean() + 0.5])


def _mask_of(ids: np.ndarray, wanted: list[int]) -> np.ndarray:
    mask = np.zeros(ids.shape, dtype=bool)
    for k in wanted:
        mask |= ids == k
    return mask


class SimTruthHandDetector(HandDetector):
    """The demonstrator's hand from the simulator's segmentation (module docstring)."""

    Params: ClassVar[type[SimTruthParams]] = SimTruthParams
    params: SimTruthParams

    def detect(self, rgb: np.ndarray) -> HandDetection | None:
        """Raises ConfigError: sim-truth needs ``detect_frame`` with a simulated recording's frame."""
        raise _no_rgb(type(self).__name__)

    def detect_frame(self, frame: Frame) -> HandDetection | None:
        """The pixels labelled ``hand`` / ``hand_palm`` as a HandDetection (score 1.0, contact False), or None."""
        ids, labels = _label_image(type(self).__name__, frame)
        hand = [k for k, name in labels.items() if name in _HAND_NAMES]
        mask = _mask_of(ids, hand)
        if int(np.count_nonzero(mask)) < self.params.min_area_px:
            return None
        box = _box_and_centroid(mask)[0]
        palm = _mask_of(ids, [k for k, name in labels.items() if name == HAND_PALM_LABEL])
        around = _box_and_centroid(palm)[0] if palm.any() else box
        wrist = np.array([(around[0] + around[2]) / 2.0, (around[1] + around[3]) / 2.0])
        return HandDetection(box_px=box, wrist_px=wrist, contact=False, score=1.0)


class SimTruthObjectDetector(ObjectDetector):
    """Every labelled object in view from the simulator's segmentation (module docstring)."""

    Params: ClassVar[type[SimTruthParams]] = SimTruthParams
    params: SimTruthParams

    def detect(self, rgb: np.ndarray) -> list[ObjectDetection]:
        """Raises ConfigError: sim-truth needs ``detect_frame`` with a simulated recording's frame."""
        raise _no_rgb(type(self).__name__)

    def detect_frame(self, frame: Frame) -> list[ObjectDetection]:
        """One detection per object id in view (tag = its name, mask, box, centroid, score 1.0), most pixels first."""
        ids, labels = _label_image(type(self).__name__, frame)
        objects = [k for k, name in labels.items() if name not in _HAND_NAMES]
        if not objects or ids.size == 0:
            return []
        counts = np.bincount(ids.ravel(), minlength=max(objects) + 1)
        seen = sorted((k for k in objects if counts[k] >= self.params.min_area_px), key=lambda k: (-counts[k], k))
        out = []
        for k in seen:
            mask = ids == k
            box, centroid = _box_and_centroid(mask)
            out.append(ObjectDetection(tag=labels[k], box_px=box, score=1.0, mask=mask, centroid_px=centroid))
        return out
