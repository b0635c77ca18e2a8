"""Small real RealSense recordings for the importer's tests, written by librealsense's own recorder from a
``software_device`` (no camera): a plane at 1 m (+1 mm per frame) with a near square at 0.5 m and a hole, seen by a
64 x 48 depth camera and an 80 x 60 colour camera 2 cm to its side; frame i's colour encodes i (``color_of``).

pyrealsense2 2.59 records ``.db3`` only. ``data/realsense-2.55.1.bag`` was written by this module under
pyrealsense2 2.55.1, the last version here whose recorder writes ROS 1 bags::

    python -m venv /tmp/rs255 && /tmp/rs255/bin/pip install pyrealsense2==2.55.1.6486 numpy
    /tmp/rs255/bin/python tests/plugins/realsense_recordings.py tests/plugins/data/realsense-2.55.1.bag 10
"""

from __future__ import annotations

import sys
import time
from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np

DEPTH_W, DEPTH_H, DEPTH_F = 64, 48, 50.0
COLOR_W, COLOR_H, COLOR_F = 80, 60, 62.0
BASELINE_M = 0.02  # depth camera to colour camera, along x
PLANE_M, NEAR_M = 1.0, 0.5
NEAR = (slice(18, 30), slice(20, 32))  # depth rows, columns of the near square
HOLE = (slice(6, 9), slice(50, 53))  # depth pixels with no reading, on the plane
PERIOD_MS = 33.0
#: the recording pyrealsense2 2.55.1 wrote (10 frames)
BAG_2551 = Path(__file__).parent / "data" / "realsense-2.55.1.bag"


def color_of(i: int) -> tuple[int, int, int]:
    return (10 * i % 256, 100, 200 - i)


def _intrinsics(rs: Any, w: int, h: int, f: float) -> Any:
    i = rs.intrinsics()
    i.width, i.height, i.fx, i.fy, i.ppx, i.ppy = w, h, f, f, w / 2 - 0.5, h / 2 - 0.5
    i.model, i.coeffs = rs.distortion.none, [0.0] * 5
    return i


def _stream(rs: Any, kind: Any, uid: int, w: int, h: int, bpp: int, fmt: Any, f: float) -> Any:
    vs = rs.video_stream()
    vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = kind, 0, uid, w, h, 30, bpp, fmt
    vs.intrinsics = _intrinsics(rs, w, h, f)
    return vs


def write_recording(
    path: str | Path,
    n_frames: int,
    *,
    skip_depth: Collection[int] = (),
    skip_color: Collection[int] = (),
    near: bool = True,
    paced: bool = False,
) -> Path:
    """A recording of ``n_frames`` depth + colour frames, through librealsense's recorder (``.db3`` on 2.59, ``.bag``
    on older versions); the frames numbered in ``skip_depth`` / ``skip_color`` are left out of that stream. near:
    draw the near square; paced: send the frames at the camera's pace (the recorder stamps their arrival, so a
    paced recording plays back at 30 frames/s in real time), else a few milliseconds apart.
    """
    import pyrealsense2 as rs

    dev = rs.software_device()
    ds, cs = dev.add_sensor("Depth"), dev.add_sensor("Color")
    dp = ds.add_video_stream(_stream(rs, rs.stream.depth, 0, DEPTH_W, DEPTH_H, 2, rs.format.z16, DEPTH_F))
    cp = cs.add_video_stream(_stream(rs, rs.stream.color, 1, COLOR_W, COLOR_H, 3, rs.format.rgb8, COLOR_F))
    ds.add_read_only_option(rs.option.depth_units, 0.001)
    ext = rs.extrinsics()
    ext.rotation, ext.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [BASELINE_M, 0.0, 0.0]
    dp.register_extrinsics_to(cp, ext)
    dev.create_matcher(rs.matchers.default)
    recorder = rs.recorder(str(path), dev)
    queue = rs.frame_queue(4 * n_frames)
    ds.open(dp)
    cs.open(cp)
    ds.start(queue)
    cs.start(queue)
    t0 = time.monotonic()
    for i in range(n_frames):
        depth = np.full((DEPTH_H, DEPTH_W), int(PLANE_M * 1000) + i, np.uint16)
        if near:
            depth[NEAR] = int(NEAR_M * 1000)
        depth[HOLE] = 0
        color = np.zeros((COLOR_H, COLOR_W, 3), np.uint8)
        color[:] = color_of(i)
        for sensor, profile, pixels, bpp, skip in ((ds, dp, depth, 2, skip_depth), (cs, cp, color, 3, skip_color)):
            if i in skip:
                continue
            f = rs.software_video_frame()
            f.pixels, f.bpp, f.stride = pixels, bpp, pixels.shape[1] * bpp
            f.timestamp, f.domain, f.frame_number = i * PERIOD_MS, rs.timestamp_domain.hardware_clock, i
            f.profile = profile.as_video_stream_profile()
            sensor.on_video_frame(f)
        # a camera's frames arrive spread in time; the recorder stamps their arrival
        time.sleep(max(0.0, t0 + (i + 1) * PERIOD_MS / 1000 - time.monotonic()) if paced else 0.005)
    for s in (ds, cs):
        s.stop()
        s.close()
    del recorder  # closing the recorder writes the file
    return Path(path)


if __name__ == "__main__":
    write_recording(sys.argv[1], int(sys.argv[2]))
