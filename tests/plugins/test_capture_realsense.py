"""RealSense import on real recordings: written by librealsense's own recorder from a ``software_device`` (no camera,
``realsense_recordings``), or the ``.bag`` pyrealsense2 2.55.1 wrote, played back, aligned and hole-filled by
librealsense, and checked against the geometry the recording holds. Every frame must come through: the counts are
exact.

pyrealsense2 is an optional extra (``viewil[realsense]``, with the system's libusb-1.0); without it the tests that
read recordings are skipped, and the skip says so. The depth/colour pairing (``FramePairer``) is tested without it.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from realsense_recordings import (
    BAG_2551,
    BASELINE_M,
    COLOR_F,
    COLOR_H,
    COLOR_W,
    DEPTH_F,
    DEPTH_H,
    DEPTH_W,
    NEAR,
    NEAR_M,
    PERIOD_MS,
    color_of,
    write_recording,
)
from viewil_capture.common import CaptureWarning
from viewil_capture.realsense import FramePairer, color_to_rgb, import_realsense

from view_core.errors import ConfigError, RecordingError
from view_core.recording import Frame, open_recording

NEEDS_RS = "pyrealsense2 (viewil[realsense]) and libusb-1.0 are not installed: pip install 'viewil[realsense]'"


@pytest.fixture(scope="module")
def rs() -> Any:
    return pytest.importorskip("pyrealsense2", reason=NEEDS_RS)


@pytest.fixture(scope="module")
def recording(rs, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("rs") / "scene.db3"
    write_recording(path, 12)
    return path


@pytest.fixture(scope="module")
def bag(rs) -> Path:
    assert BAG_2551.is_file(), f"the test recording {BAG_2551} is missing"
    return BAG_2551


def source_index(frame: Frame) -> int:
    """Which source frame this is: its colour encodes it."""
    i = int(frame.rgb[0, 0, 0]) // 10
    assert tuple(frame.rgb[5, 5]) == color_of(i)
    return i


def check_geometry(frame: Frame, i: int) -> None:
    """Depth aligned to colour and the hole filled, as the recording's geometry says (``realsense_recordings``)."""
    d = frame.depth_m
    # the near square, projected into the colour camera: u_c = f_c (x + b) / z + c_c (viewil pixel edges)
    cols = np.arange(NEAR[1].start, NEAR[1].stop) + 0.5
    x = (cols - DEPTH_W / 2) / DEPTH_F * NEAR_M
    u = COLOR_F * (x + BASELINE_M) / NEAR_M + COLOR_W / 2
    rows = np.arange(NEAR[0].start, NEAR[0].stop) + 0.5
    v = COLOR_F * (rows - DEPTH_H / 2) / DEPTH_F + COLOR_H / 2
    inner = (slice(int(v[0]) + 1, int(v[-1]) - 1), slice(int(u[0]) + 1, int(u[-1]) - 1))
    assert np.all(d[inner] == pytest.approx(NEAR_M)), i
    plane = (1000 + i) / 1000
    # the plane, where the depth camera sees it, away from the near square's edges
    assert d[2, 60] == pytest.approx(plane) and d[50, 5] == pytest.approx(plane)
    # the hole (depth pixels 50-52, rows 6-8 -> colour about u 66, v 7) is filled from the plane around it
    hole_u = int(COLOR_F * ((51.5 - DEPTH_W / 2) / DEPTH_F * plane + BASELINE_M) / plane + COLOR_W / 2)
    hole_v = int(COLOR_F * (7.5 - DEPTH_H / 2) / DEPTH_F + COLOR_H / 2)
    assert d[hole_v, hole_u] == pytest.approx(plane)


def test_import_aligns_depth_to_colour_and_fills_holes(recording, tmp_path):
    with pytest.warns(CaptureWarning, match="identity"):
        summary = import_realsense(recording, tmp_path / "out")
    rec = open_recording(tmp_path / "out")
    assert (rec.camera.width_px, rec.camera.height_px) == (COLOR_W, COLOR_H)
    # the colour stream's intrinsics, moved to viewil's pixel centres (+0.5)
    assert (rec.camera.fx_px, rec.camera.cx_px, rec.camera.cy_px) == (COLOR_F, COLOR_W / 2, COLOR_H / 2)
    assert rec.depth_scale_m == pytest.approx(0.001)
    assert (summary.n_frames, summary.dropped, summary.notes) == (12, 0, ())
    assert [source_index(rec.frame(k)) for k in range(len(rec))] == list(range(12))
    for k in range(len(rec)):
        frame = rec.frame(k)
        assert frame.time_s == pytest.approx(k * PERIOD_MS / 1000, abs=1e-6)
        check_geometry(frame, k)
    assert rec.provenance["dropped"] == {"no_depth": 0, "repeated": 0, "missing_numbers": 0}
    assert rec.provenance["unpaired_depth"] == 0


def test_a_bag_written_by_pyrealsense2_2_55_imports_every_frame(bag, tmp_path):
    # the pipeline this importer used before delivered 9 of these 10 frames, the first one never
    for run in range(5):  # the sensors' start order once lost the first colour frames in 1 import of 3
        out = tmp_path / f"out{run}"
        summary = import_realsense(bag, out, base_from_camera=np.eye(4))
        rec = open_recording(out)
        assert (summary.n_frames, summary.dropped, len(rec)) == (10, 0, 10), run
        assert [source_index(rec.frame(k)) for k in range(10)] == list(range(10)), run
    for k in range(10):
        frame = rec.frame(k)
        assert frame.time_s == pytest.approx(k * PERIOD_MS / 1000, abs=1e-6)
        check_geometry(frame, k)
    assert rec.provenance["pyrealsense2"] and rec.provenance["playback"].startswith("sensor-level")


def test_frames_left_out_of_a_recording_are_counted(rs, tmp_path):
    src = tmp_path / "gaps.db3"
    write_recording(src, 12, skip_depth={5}, skip_color={8})
    with pytest.warns(CaptureWarning) as caught:
        summary = import_realsense(src, tmp_path / "out", base_from_camera=np.eye(4))
    rec = open_recording(tmp_path / "out")
    # colour 5 has no depth within half a frame period, colour 8 never came (its depth is left unpaired)
    assert [source_index(rec.frame(k)) for k in range(len(rec))] == [0, 1, 2, 3, 4, 6, 7, 9, 10, 11]
    assert (summary.n_frames, summary.dropped) == (10, 2)
    assert rec.provenance["dropped"] == {"no_depth": 1, "repeated": 0, "missing_numbers": 1}
    assert rec.provenance["unpaired_depth"] == 1
    assert rec.provenance["pairing"]["max_dt_ms"] == pytest.approx(500 / 30)
    message = "; ".join(str(w.message) for w in caught)
    assert "1 colour frames with no depth frame within 16.6667 ms" in message
    assert "1 colour frame numbers missing" in message and "1 depth frames paired with no colour frame" in message
    for k in range(len(rec)):
        check_geometry(rec.frame(k), source_index(rec.frame(k)))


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
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        summary = import_realsense(recording, tmp_path / "out", base_from_camera=T)
    assert not caught
    np.testing.assert_allclose(open_recording(tmp_path / "out").camera.world_from_camera, T)
    prov = open_recording(tmp_path / "out").provenance
    assert prov["importer"] == "viewil_capture.realsense" and summary.dropped == 0


def test_bad_inputs_name_the_file(rs, tmp_path):
    with pytest.raises(RecordingError, match=r"scene.mp4: expected a RealSense recording"):
        import_realsense(tmp_path / "scene.mp4", tmp_path / "out")
    with pytest.raises(RecordingError, match="no such file"):
        import_realsense(tmp_path / "missing.db3", tmp_path / "out")
    junk = tmp_path / "junk.db3"
    junk.write_bytes(b"not a bag" * 10)
    with pytest.raises(RecordingError, match=r"junk.db3: pyrealsense2 .* cannot play it back"):
        import_realsense(junk, tmp_path / "out")
    with pytest.raises(ConfigError, match="max_dt_ms"):
        import_realsense(junk, tmp_path / "out", max_dt_ms=-1.0)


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


# pairing depth with colour by time (no pyrealsense2 needed) ----------------------------------------------------------
def pair_all(pairer: FramePairer, arrivals: list[tuple[str, float]]) -> list[tuple[float, float | None]]:
    """Feed (stream, t_ms) arrivals (the frame is its own time) -> (colour t, paired depth t or None), in order."""
    out = []
    for stream, t in arrivals:
        out += pairer.add_depth(t, t) if stream == "d" else pairer.add_color(t, t)
    out += pairer.finish()
    return [(p.t_ms, p.depth) for p in out]


def test_each_colour_frame_takes_the_nearest_depth_frame_whatever_the_arrival_order():
    depth_first = [(s, t) for t in (0.0, 33.0, 66.0) for s in ("d", "c")]
    colour_first = [(s, t) for t in (0.0, 33.0, 66.0) for s in ("c", "d")]
    for arrivals in (depth_first, colour_first):
        pairer = FramePairer(16.5)
        assert pair_all(pairer, arrivals) == [(0.0, 0.0), (33.0, 33.0), (66.0, 66.0)]
        assert pairer.unpaired_depth == 0
    # depth 2 ms late, colour arriving before its depth frame: still the nearest one
    pairer = FramePairer(16.5)
    arrivals = [("c", 0.0), ("d", 2.0), ("c", 33.0), ("d", 35.0), ("c", 66.0), ("d", 68.0)]
    assert pair_all(pairer, arrivals) == [(0.0, 2.0), (33.0, 35.0), (66.0, 68.0)]


def test_a_colour_frame_without_depth_close_enough_is_unpaired_and_stray_depth_frames_are_counted():
    pairer = FramePairer(16.5)
    arrivals = [("d", 0.0), ("c", 0.0), ("c", 33.0), ("d", 66.0), ("c", 66.0), ("d", 99.0), ("d", 132.0)]
    assert pair_all(pairer, arrivals) == [(0.0, 0.0), (33.0, None), (66.0, 66.0)]
    assert pairer.unpaired_depth == 2  # 99 and 132 ms: no colour frame took them
    # a depth stream twice as fast: every other depth frame is left, one-to-one
    pairer = FramePairer(8.0)
    arrivals = [("d", t) for t in (0.0, 16.5, 33.0, 49.5, 66.0)] + [("c", t) for t in (0.0, 33.0, 66.0)]
    assert pair_all(pairer, arrivals) == [(0.0, 0.0), (33.0, 33.0), (66.0, 66.0)]
    assert pairer.unpaired_depth == 2


def test_the_pairer_holds_a_bounded_number_of_frames():
    pairer = FramePairer(16.5, max_pending=3)
    for k in range(10):  # a depth stream with no colour frame yet
        pairer.add_depth(k * 33.0, k)
    assert len(pairer._depths) == 3 and pairer.unpaired_depth == 7
    decided = []
    for k in range(10):  # a colour stream whose depth frames stopped long ago
        decided += pairer.add_color(1000.0 + k * 33.0, k)
    assert len(pairer._colors) <= 3 and all(p.depth is None for p in decided) and len(decided) >= 7
    with pytest.raises(ConfigError, match="max_dt_ms"):
        FramePairer(float("nan"))
