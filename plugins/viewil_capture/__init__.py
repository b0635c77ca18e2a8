"""Real recordings and calibration: importers into the ``viewil-rgbd`` format, ChArUco calibration, palette picking.

- ``import_tum`` (``viewil_capture.tum``): a folder in the TUM RGB-D convention (rgb/, depth/, rgb.txt, depth.txt).
- ``import_realsense`` (``viewil_capture.realsense``): an Intel RealSense recording (.db3 / .bag) through
  pyrealsense2 (``pip install 'viewil[realsense]'``), depth aligned to colour, holes filled by librealsense.
- ``calibrate_recording`` / ``write_extrinsics`` (``viewil_capture.calibrate``): camera-to-base extrinsics from a
  ChArUco board, still at a known pose or held by the gripper (hand-eye), written into ``recording.json``.
- ``write_show_video`` / ``frame_detections`` (``viewil_capture.show``): a recording with its detections drawn.
- ``pick_hsv`` / ``merge_palette`` (``viewil_capture.palette_pick``): HSV ranges from picked pixels, into a palette.

The ``viewil recording``, ``viewil calibrate`` and ``viewil palette`` commands (``viewil_capture.cli``) come
through the ``viewil.commands`` entry points. OpenCV and pyrealsense2 are imported only when used.
"""

from viewil_capture.calibrate import BoardSpec, Calibration, calibrate_recording, write_extrinsics
from viewil_capture.palette_pick import merge_palette, pick_hsv
from viewil_capture.realsense import import_realsense
from viewil_capture.show import frame_detections, write_show_video
from viewil_capture.tum import Intrinsics, import_tum

__all__ = [
    "BoardSpec",
    "Calibration",
    "calibrate_recording",
    "write_extrinsics",
    "import_tum",
    "Intrinsics",
    "import_realsense",
    "write_show_video",
    "frame_detections",
    "pick_hsv",
    "merge_palette",
]
