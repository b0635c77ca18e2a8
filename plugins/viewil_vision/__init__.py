"""Colour-based detectors for prior extraction from RGB-D video (OpenCV; ``pip install 'viewil[vision]'``).

- ``MarkerHandDetector`` (entry point ``marker``, group ``viewil.hand_detectors``): the hand by the colour of a
  glove or wristband; wrist pixel by ``wrist_rule`` (the palm patch's box centre by default, the blob's
  centroid, or its arm end).
- ``ColorObjectDetector`` (entry point ``color``, group ``viewil.object_detectors``): objects by colour from a
  palette file (``load_palette``; ``DEFAULT_PALETTE`` matches the simulated cup and four distractor colours).
- ``MediaPipeHandDetector`` (entry point ``mediapipe``): MediaPipe Tasks' HandLandmarker with a user-supplied
  ``.task`` model, wrist = landmark 0 (``pip install 'viewil[mediapipe]'``, imported when a detector is built).
- ``SimTruthHandDetector`` / ``SimTruthObjectDetector`` (entry points ``sim-truth`` in both groups): the hand and
  the objects read from a simulated recording's segmentation (simulator truth, for ablations; no image analysis).
- ``viewil_vision.hsv``: the shared segmentation (HSV ranges, blobs, boxes, centroids, scores).
"""

from viewil_vision.color import ColorObjectDetector, ColorParams
from viewil_vision.hsv import Blob, HsvRange
from viewil_vision.marker import MarkerHandDetector, MarkerParams, wrist_pixel
from viewil_vision.mediapipe_hand import MediaPipeHandDetector, MediaPipeHandParams, detection_from_landmarks
from viewil_vision.palette import DEFAULT_PALETTE, Palette, check_palette, load_palette
from viewil_vision.sim_truth import SimTruthHandDetector, SimTruthObjectDetector, SimTruthParams

__all__ = [
    "Blob",
    "ColorObjectDetector",
    "ColorParams",
    "DEFAULT_PALETTE",
    "HsvRange",
    "MarkerHandDetector",
    "MarkerParams",
    "MediaPipeHandDetector",
    "MediaPipeHandParams",
    "Palette",
    "SimTruthHandDetector",
    "SimTruthObjectDetector",
    "SimTruthParams",
    "check_palette",
    "detection_from_landmarks",
    "load_palette",
    "wrist_pixel",
]
