"""``mediapipe``: the demonstrator's bare hand found by Google's MediaPipe Hand Landmarker (``pip install
'viewil[mediapipe]'``).

MediaPipe's Tasks API (``mediapipe.tasks.python.vision.HandLandmarker``, running mode IMAGE) finds up to
``num_hands`` hands, each as 21 landmarks normalised to the image (x by its width, y by its height) and a handedness
category with a score. The most confident hand becomes the ``HandDetection`` (``detection_from_landmarks``):

- wrist: landmark 0, in pixels (u = x * W, v = y * H, the continuous frame where pixel (i, j) spans [i, i + 1]),
  clipped to the image (MediaPipe places landmarks of a hand cut by the border outside [0, 1]);
- box: the landmarks' extent, widened by ``box_margin`` of its width (height) on the left and right (top and
  bottom), clipped to the W x H frame;
- score: the handedness score MediaPipe reports, in [0, 1];
- contact: always False, decided later from the hand and object positions in 3-D, as for ``marker``.

MediaPipe (>= 1.2) ships no model: download ``hand_landmarker.task`` from Google's MediaPipe "Hand landmark
detection" page (``MODEL_PAGE``) and pass its path as ``model_path`` (default: ``hand_landmarker.task`` in the
working folder). ``mediapipe`` is imported when a detector is created, never when this module is, so
``viewil plugins list`` and the rest of viewil work without it.

The calls are mediapipe 1.5.0's (checked against the installed package): ``mediapipe.tasks.python.BaseOptions(
model_asset_path=...)``, ``vision.HandLandmarkerOptions``, ``vision.RunningMode.IMAGE``,
``vision.HandLandmarker.create_from_options`` and ``mp.Image(image_format=mp.ImageFormat.SRGB, data=...)``. A file
MediaPipe cannot load (not a zip, a zip without the two ``.tflite`` models, a model that is not a valid
flatbuffer) raises RuntimeError, ValueError or FileNotFoundError there; each becomes a ``ModelFileError`` naming
the file. mediapipe 1.5.0 declares ``opencv-contrib-python``, which would replace viewil's
``opencv-python-headless``: install it without its dependencies (``scripts/setup.sh``).
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import Any, ClassVar

import numpy as np
from pydantic import Field, field_validator

from view_core.arrays import as_array
from view_core.errors import ConfigError, ModelFileError, PluginLoadError, ShapeError
from view_core.interfaces import HandDetection, HandDetector
from view_core.params import Params
from view_core.registry import INSTALL_HINTS
from viewil_vision.hsv import check_rgb

__all__ = [
    "MODEL_PAGE",
    "N_LANDMARKS",
    "MediaPipeHandDetector",
    "MediaPipeHandParams",
    "detection_from_landmarks",
]

#: where the model file comes from (the "Models" section of Google's Hand landmark detection page)
MODEL_PAGE = "https://ai.google.dev/edge/mediapipe/solutions/vision/hand_landmarker#models"
#: landmarks per hand in MediaPipe's hand model; 0 is the wrist
N_LANDMARKS = 21


class MediaPipeHandParams(Params):
    """``MediaPipeHandDetector``'s parameters."""

    model_path: str = Field(
        "hand_landmarker.task",
        min_length=1,
        description="the Hand Landmarker model, a .task file (hand_landmarker.task from Google's MediaPipe 'Hand "
        "landmark detection' page); a relative path is taken from the working folder",
    )
    num_hands: int = Field(2, ge=1, le=8, description="hands MediaPipe looks for; the most confident is returned")
    min_detection_confidence: float = Field(
        0.5, ge=0.0, le=1.0, description="MediaPipe's min_hand_detection_confidence (palm detector score)"
    )
    min_presence_confidence: float = Field(
        0.5, ge=0.0, le=1.0, description="MediaPipe's min_hand_presence_confidence (landmark model's hand score)"
    )
    box_margin: float = Field(
        0.1, ge=0.0, le=2.0, description="fraction of the landmarks' box width (height) added on each side"
    )

    @field_validator("model_path")
    @classmethod
    def _task_file(cls, value: str) -> str:
        if not value.endswith(".task"):
            raise ValueError(f"expected a MediaPipe .task model file (hand_landmarker.task), got {value!r}")
        return value


def detection_from_landmarks(
    landmarks_xy_norm: np.ndarray, score: float, width: int, height: int, margin: float
) -> HandDetection:
    """One MediaPipe hand as a ``HandDetection`` (module docstring).

    landmarks_xy_norm: (21, 2) float, MediaPipe's normalised (x, y), landmark 0 the wrist (values may lie outside
    [0, 1]; ShapeError for another shape or a non-finite value); score: MediaPipe's handedness score; width,
    height: the image's size, pixels; margin: the fraction of the box's width (height) added on each side.
    Returns box_px: (4,) x0, y0, x1, y1 and wrist_px: (2,) (u, v), pixels, both clipped to the W x H frame.
    """
    xy = as_array("detection_from_landmarks.landmarks_xy_norm", landmarks_xy_norm, (N_LANDMARKS, 2))
    if width < 1 or height < 1:
        raise ShapeError(f"detection_from_landmarks: image size must be at least 1 x 1, got {width} x {height}")
    size = np.array([width, height], dtype=np.float64)
    px = xy * size
    lo, hi = px.min(axis=0), px.max(axis=0)
    pad = margin * (hi - lo)
    low = np.clip(lo - pad, 0.0, size)
    high = np.clip(hi + pad, 0.0, size)
    return HandDetection(
        box_px=np.concatenate([low, high]),
        wrist_px=np.clip(px[0], 0.0, size),
        contact=False,
        score=float(np.clip(score, 0.0, 1.0)),
    )


def _mediapipe() -> tuple[ModuleType, ModuleType, ModuleType]:
    """(mediapipe, mediapipe.tasks.python, mediapipe.tasks.python.vision), or PluginLoadError with the extra."""
    try:
        return (
            importlib.import_module("mediapipe"),
            importlib.import_module("mediapipe.tasks.python"),
            importlib.import_module("mediapipe.tasks.python.vision"),
        )
    except ImportError as exc:
        raise PluginLoadError(
            f"the mediapipe hand detector needs the mediapipe package ({type(exc).__name__}: {exc}); install it "
            f"with: pip install '{INSTALL_HINTS['mediapipe']}'",
            group="hand_detectors",
            name="mediapipe",
        ) from exc


def _model_file(model_path: str) -> Path:
    """The model file as an absolute path, checked to be a readable file; ConfigError (missing) or ModelFileError
    (not a file, unreadable) naming the path.
    """
    given = Path(model_path).expanduser()
    path = given.absolute()
    where = f"{model_path!r}" + ("" if given.is_absolute() else f" (from the working folder: {path})")
    get = f'download hand_landmarker.task from Google\'s MediaPipe "Hand landmark detection" page ({MODEL_PAGE})'
    if not path.exists():
        raise ConfigError(
            f"mediapipe hand detector: model_path {where}: no such file; {get} and pass its path as model_path",
            key="model_path",
        )
    if not path.is_file():
        raise ModelFileError(f"mediapipe hand detector: model_path {where} is not a file; {get}", path=path)
    try:
        with path.open("rb") as f:
            f.read(1)
    except OSError as exc:
        raise ModelFileError(f"mediapipe hand detector: model_path {where} cannot be read: {exc}", path=path) from exc
    return path


class MediaPipeHandDetector(HandDetector):
    """The demonstrator's bare hand by MediaPipe's Hand Landmarker (module docstring). ``close()`` frees MediaPipe's
    graph; it is safe to call twice, and the detector is a context manager.
    """

    Params: ClassVar[type[MediaPipeHandParams]] = MediaPipeHandParams
    params: MediaPipeHandParams

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        mp, tasks, vision = _mediapipe()
        p = self.params
        path = _model_file(p.model_path)
        options = vision.HandLandmarkerOptions(
            base_options=tasks.BaseOptions(model_asset_path=str(path)),
            running_mode=vision.RunningMode.IMAGE,
            num_hands=p.num_hands,
            min_hand_detection_confidence=p.min_detection_confidence,
            min_hand_presence_confidence=p.min_presence_confidence,
        )
        try:
            landmarker = vision.HandLandmarker.create_from_options(options)
        except (RuntimeError, ValueError, OSError) as exc:  # MediaPipe's errors for a file that is not its model
            raise ModelFileError(
                f"mediapipe hand detector: MediaPipe cannot load {str(path)!r} as a Hand Landmarker model "
                f"({type(exc).__name__}: {exc}); expected hand_landmarker.task from {MODEL_PAGE}",
                path=path,
            ) from exc
        self._mp = mp
        self._landmarker: Any = landmarker

    def detect(self, rgb: np.ndarray) -> HandDetection | None:
        """rgb: (H, W, 3) uint8 -> the most confident hand MediaPipe finds (contact False), or None."""
        image = check_rgb(type(self).__name__, rgb)
        if self._landmarker is None:
            raise RuntimeError(f"{type(self).__name__}.detect: the detector was closed")
        height, width = image.shape[:2]
        frame = self._mp.Image(image_format=self._mp.ImageFormat.SRGB, data=np.ascontiguousarray(image))
        result = self._landmarker.detect(frame)
        best: tuple[float, np.ndarray] | None = None
        for landmarks, handedness in zip(result.hand_landmarks, result.handedness, strict=True):
            # MediaPipe's containers leave unset fields None: a hand without both coordinates of every landmark
            # is skipped, a category without a score counts as 0
            if any(lm.x is None or lm.y is None for lm in landmarks):
                continue
            score = max((float(c.score) for c in handedness if c.score is not None), default=0.0)
            if best is None or score > best[0]:
                best = (score, np.array([[lm.x, lm.y] for lm in landmarks], dtype=np.float64))
        if best is None:
            return None
        return detection_from_landmarks(best[1], best[0], width, height, self.params.box_margin)

    def close(self) -> None:
        """Free MediaPipe's graph; safe to call twice."""
        landmarker, self._landmarker = self._landmarker, None
        if landmarker is not None:
            landmarker.close()

    def __enter__(self) -> MediaPipeHandDetector:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
