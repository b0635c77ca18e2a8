"""RealSense import on real recordings: written by librealsense's own recorder from a ``software_device`` (no camera),
played back, aligned and hole-filled by librealsense, and checked against the geometry the test put in them.

pyrealsense2 is an optional extra (``viewil[realsense]``, with the system's libusb-1.0); without it these tests
are skipped, and the skip says so.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from viewil_capture.common import CaptureWarning
from viewil_capture.realsense import color_to_rgb, import_realsense

from view_core.errors import RecordingError
from view_core.recording import open_recording

rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 (viewil[realsense]) and libusb-1.0 are not installed")

DEPTH_W, DEPTH_H, DEPTH_F = 64, 48, 50.0
COLOR_W, COLOR_H, COLOR_F = 80, 60, 62.0
BASELINE_M = 0.02  # depth camera to colour camera, along x
PLANE_M, NEAR_M = 1.0, 0.5
NEAR = (slice(18, 30), slice(20, 32))  # depth rows, columns of the near square
HOLE = (slice(6, 9), slice(50, 53))  # depth pixels with no reading, on the plane
PERIOD_MS = 33.0


def intrinsics(w: int, h: int, f: float) -> object:
    i = rs.intrinsics()
    i.width, i.height, i.fx, i.fy, i.ppx, i.ppy = w, h, f, f, w / 2 - 0.5, h / 2 - 0.5
    i.model, i.coeffs = rs.distortion.none, [0.0] * 5
    return i


def color_of(i: int) -> tuple[int, int, int]:
    return (10 * i % 256, 100, 200 - i)


def write_recording(path, n_frames: int) -> None:
    """A .db3 of ``n_frames`` depth + colour frames, through librealsense's recorder."""
    dev = rs.software_device()
    ds, cs = dev.add_sensor("Depth"), dev.add_sensor("Color")
    vs = rs.video_stream()
    vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = (
        rs.stream.depth,
        0,
        0,
        DEPTH_W,
        DEPTH_H,
        30,
        2,
        rs.format.z16,
    )
    vs.intrinsics = intrinsics(DEPTH_W, DEPTH_H, DEPTH_F)
    dp = ds.add_video_stream(vs)
    cv = rs.video_stream()
    cv.type, cv.index, cv.uid, cv.width, cv.height, cv.fps, cv.bpp, cv.fmt = (
        rs.stream.color,
        0,
        1,
        COLOR_W,
        COLOR_H,
        30,
        3,
        rs.format.rgb8,
    )
    cv.intrinsics = intrinsics(COLOR_W, COLOR_H, COLOR_F)
    cp = cs.add_video_stream(cv)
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
    for i in range(n_frames):
        depth = np.full((DEPTH_H, DEPTH_W), int(PLANE_M * 1000) + i, np.uint16)
        depth[NEAR] = int(NEAR_M * 1000)
        depth[HOLE] = 0
        color = np.zeros((COLOR_H, COLOR_W, 3), np.uint8)
        color[:] = color_of(i)
        for sensor, profile, pixels, bpp in ((ds, dp, depth, 2), (cs, cp, color, 3)):
            f = rs.software_video_frame()
            f.pixels, f.bpp, f.stride = pixels, bpp, pixels.shape[1] * bpp
            f.timestamp, f.domain, f.frame_number = i * PERIOD_MS, rs.timestamp_domain.hardware_clock, i
            f.profile = profile.as_video_stream_profile()
            sensor.on_video_frame(f)
        time.sleep(0.005)  # a camera's frames arrive spread in time; the recorder stamps their arrival
    for s in (ds, cs):
        s.stop()
        s.close()
    del recorder  # closing the recorder writes the file


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rs") / "scene.db3"
    write_recording(path, 12)
    return path


def test_import_aligns_depth_to_colour_and_fills_holes(recording, tmp_path):
    with pytest.warns(CaptureWarning, match="identity"):
        summary = import_realsense(recording, tmp_path / "out")
    rec = open_recording(tmp_path / "out")
    assert (rec.camera.width_px, rec.camera.height_px) == (COLOR_W, COLOR_H)
    # the colour stream's intrinsics, moved to viewil's pixel centres (+0.5)
    assert (rec.camera.fx_px, rec.camera.cx_px, rec.camera.cy_px) == (COLOR_F, COLOR_W / 2, COLOR_H / 2)
    assert rec.depth_scale_m == pytest.approx(0.001)
    assert len(rec) == summary.n_frames and len(rec) >= 12 - summary.dropped and len(rec) >= 10
    for k in range(len(rec)):
        frame = rec.frame(k)
        # which source frame this is: the colour encodes it, and the plane's depth (1000 + i mm) must agree
        i = int(frame.rgb[0, 0, 0]) // 10
        assert tuple(frame.rgb[5, 5]) == color_of(i)
        assert frame.time_s == pytest.approx((i - int(rec.frame(0).rgb[0, 0, 0]) // 10) * PERIOD_MS / 1000, abs=1e-6)
        d = frame.depth_m
        # the near square, projected into the colour camera: u_c = f_c (x + b) / z + c_c (viewil pixel edges)
        cols = np.arange(NEAR[1].start, NEAR[1].stop) + 0.5
        x = (cols - DEPTH_W / 2) / DEPTH_F * NEAR_M
        u = COLOR_F * (x + BASELINE_M) / NEAR_M + COLOR_W / 2
        rows = np.arange(NEAR[0].start, NEAR[0].stop) + 0.5
        v = COLOR_F * (rows - DEPTH_H / 2) / DEPTH_F + COLOR_H / 2
        inner = (slice(int(v[0]) + 1, int(v[-1]) - 1), slice(int(u[0]) + 1, int(u[-1]) - 1))
        assert np.all(d[inner] == pytest.approx(NEAR_M)), k
        plane = (1000 + i) / 1000
        # the plane, where the depth camera sees it, away from the near square's edges
        assert d[2, 60] == pytest.approx(plane) and d[50, 5] == pytest.approx(plane)
        # the hole (depth pixels 50-52, rows 6-8 -> colour about u 66, v 7) is filled from the plane around it
        hole_u = int(COLOR_F * ((51.5 - DEPTH_W / 2) / DEPTH_F * plane + BASELINE_M) / plane + COLOR_W / 2)
        hole_v = int(COLOR_F * (7.5 - DEPTH_H / 2) / DEPTH_F + COLOR_H / 2)
        assert d[hole_v, hole_u] == pytest.approx(plane)


def test_without_hole_filling_the_hole_stays_a_hole(recording, tmp_path):
    import_realsense(recording, tmp_path / "out", hole_filling=None, base_from_camera=np.eye(4))
    d = open_recording(tmp_path / "out").depth_m(0)
    plane = d[2, 60]
    hole_u = int(COLOR_F * ((51.5 - DEPTH_W / 2) / DEPTH_F * plane + BASELINE_M) / plane + COLOR_W / 2)
    hole_v = int(COLOR_F * (7.5 - DEPTH_H / 2) / DEPTH_F + COLOR_H / 2)
    assert np.isnan(d[hole_v, hole_u])


def test_given_extrinsics_are_stored_without_warning(recording, tmp_path):
    T = np.eye(4)
    T[:3, 3] = (0.5, -0.2, 0.8)
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        summary = import_realsense(recording, tmp_path / "out", base_from_camera=T)
    assert not [w for w in caught if "identity" in str(w.message)]
    np.testing.assert_allclose(open_recording(tmp_path / "out").camera.world_from_camera, T)
    prov = open_recording(tmp_path / "out").provenance
    assert prov["importer"] == "viewil_capture.realsense" and prov["dropped"]["incomplete"] <= summary.dropped


def test_bad_inputs_name_the_file(tmp_path):
    with pytest.raises(RecordingError, match=r"scene.mp4: expected a RealSense recording"):
        import_realsense(tmp_path / "scene.mp4", tmp_path / "out")
    with pytest.raises(RecordingError, match="no such file"):
        import_realsense(tmp_path / "missing.db3", tmp_path / "out")
    junk = tmp_path / "junk.db3"
    junk.write_bytes(b"not a bag" * 10)
    with pytest.raises(RecordingError, match=r"junk.db3: pyrealsense2 .* cannot play it back"):
        import_realsense(junk, tmp_path / "out")


def test_color_formats_convert_to_rgb():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    assert np.array_equal(color_to_rgb("rgb8", rgb.ravel(), width_px=3, height_px=2), rgb)
    assert np.array_equal(color_to_rgb("bgr8", rgb[:, :, ::-1].ravel(), width_px=3, height_px=2), rgb)
    rgba = np.concatenate([rgb, np.full((2, 3, 1), 255, np.uint8)], axis=2)
    assert np.array_equal(color_to_rgb("rgba8", rgba.ravel(), width_px=3, height_px=2), rgb)
    # YUYV of a mid-grey (Y 128, U = V = 128) is grey
    yuyv = np.full((2, 4, 2), 128, np.uint8)
    out = color_to_rgb("yuyv", yuyv.ravel(), width_px=4, height_px=2)
    assert out.shape == (2, 4, 3) and np.all(np.abs(out.astype(int) - 128) <= 2)
    with pytest.raises(ValueError, match="not supported"):
        color_to_rgb("raw16", rgb.ravel(), width_px=3, height_px=2)
