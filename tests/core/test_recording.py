"""The viewil-rgbd recording format: round trip, lazy reading, every corruption named, and the depth-hole rule."""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from view_core import recording as rec
from view_core.errors import ShapeError, ViewilError
from view_core.model import Camera
from view_core.recording import (
    Frame,
    RecordingError,
    RecordingWriter,
    depth_at,
    fill_depth_holes,
    open_recording,
)

W, H = 32, 24


def camera(width: int = W, height: int = H) -> Camera:
    T = np.eye(4)
    T[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # a rotation about z
    T[:3, 3] = [0.5, -0.2, 1.4]
    return Camera(width_px=width, height_px=height, fx_px=30.0, fy_px=31.0, cx_px=16.0, cy_px=12.0, world_from_camera=T)


def frames(n: int = 3, seed: int = 0) -> list[tuple[float, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
        depth = rng.uniform(0.3, 2.5, (H, W))
        depth[3, 4] = np.nan  # a sensor hole
        depth[5, 6] = 0.0  # "no reading" written as 0
        depth[7, 8] = -1.0
        depth[9, 10] = np.inf
        out.append((0.05 * i, rgb, depth))
    return out


def write(path: Path, n: int = 3, **kwargs) -> Path:
    with RecordingWriter(path=path, camera=camera(), provenance={"source": "test", "seed": 0}, **kwargs) as w:
        for t, rgb, depth in frames(n):
            w.write(t, rgb, depth)
    return path


def sidecar(path: Path) -> dict:
    return json.loads((path / "recording.json").read_text())


def rewrite(path: Path, **changes) -> None:
    data = sidecar(path)
    for k, v in changes.items():
        if v is None:
            del data[k]
        else:
            data[k] = v
    (path / "recording.json").write_text(json.dumps(data))


# round trip -------------------------------------------------------------------------------------------------------
def test_a_written_recording_reads_back(tmp_path):
    path = write(tmp_path / "r")
    r = open_recording(path)
    assert len(r) == 3 and r.depth_scale_m == 0.001
    assert r.provenance == {"source": "test", "seed": 0}
    np.testing.assert_allclose(r.times_s, [0.0, 0.05, 0.1])
    cam = camera()
    assert (r.camera.width_px, r.camera.height_px, r.camera.fx_px, r.camera.fy_px) == (W, H, 30.0, 31.0)
    np.testing.assert_array_equal(r.camera.world_from_camera, cam.world_from_camera)
    data = sidecar(path)
    assert data["format"] == "viewil-rgbd" and data["version"] == 1 and data["n_frames"] == 3
    for (t, rgb, depth), frame in zip(frames(), r, strict=True):
        assert isinstance(frame, Frame) and frame.time_s == t
        np.testing.assert_array_equal(frame.rgb, rgb)  # PNG is lossless
        assert frame.depth_m.dtype == np.float32 and frame.depth_m.shape == (H, W)
        holes = ~(np.isfinite(depth) & (depth > 0))
        np.testing.assert_array_equal(np.isnan(frame.depth_m), holes)  # holes are NaN, never 0 m
        # millimetre quantisation: within half a unit (float32 adds < 1e-6 m)
        np.testing.assert_allclose(frame.depth_m[~holes], depth[~holes], atol=0.0005 + 1e-6)
    assert not np.any(r.frame(1).depth_m == 0)


def test_the_files_are_plain_pngs_of_the_documented_kind(tmp_path):
    path = write(tmp_path / "r", n=1)
    color = cv2.imread(str(path / "color/000000.png"), cv2.IMREAD_UNCHANGED)
    depth = cv2.imread(str(path / "depth/000000.png"), cv2.IMREAD_UNCHANGED)
    assert color.shape == (H, W, 3) and color.dtype == np.uint8
    assert depth.shape == (H, W) and depth.dtype == np.uint16
    _, rgb, d = frames(1)[0]
    np.testing.assert_array_equal(color[:, :, ::-1], rgb)  # stored as RGB (OpenCV reads BGR)
    assert depth[5, 6] == 0 and depth[0, 0] == round(d[0, 0] * 1000)


def test_another_depth_scale(tmp_path):
    path = write(tmp_path / "r", n=1, depth_scale_m=0.0001)
    _, _, depth = frames(1)[0]
    got = open_recording(path).frame(0).depth_m
    np.testing.assert_allclose(got[0, 0], depth[0, 0], atol=0.00005 + 1e-6)


def test_a_valid_depth_below_one_unit_is_the_smallest_reading_not_a_hole(tmp_path):
    with RecordingWriter(path=tmp_path / "r", camera=camera()) as w:
        w.write(0.0, np.zeros((H, W, 3), np.uint8), np.full((H, W), 0.0002))
    assert np.all(open_recording(tmp_path / "r").depth_m(0) == np.float32(0.001))


def test_frames_are_read_lazily(tmp_path, monkeypatch):
    path = write(tmp_path / "r")
    (path / "depth/000002.png").write_bytes(b"garbage")  # only reading frame 2 notices
    calls = []
    real = rec._cv2
    monkeypatch.setattr(rec, "_cv2", lambda: calls.append(1) or real())
    r = open_recording(path)
    assert calls == []  # opening decodes nothing
    it = iter(r)
    assert inspect.isgenerator(it)
    assert next(it).index == 0 and next(it).index == 1
    with pytest.raises(RecordingError, match=r"depth/000002.png \(frame 2\): not a readable PNG"):
        next(it)


def test_frame_index_out_of_range(tmp_path):
    r = open_recording(write(tmp_path / "r", n=2))
    with pytest.raises(IndexError, match="frame 2 out of range: the recording has 2 frames"):
        r.frame(2)
    with pytest.raises(IndexError):
        r.frame(-1)


# corrupt or inconsistent recordings --------------------------------------------------------------------------------
def test_an_unfinished_recording_has_no_sidecar_and_does_not_open(tmp_path):
    path = tmp_path / "r"
    with pytest.raises(RuntimeError, match="boom"), RecordingWriter(path=path, camera=camera()) as w:
        w.write(0.0, np.zeros((H, W, 3), np.uint8), np.ones((H, W)))
        raise RuntimeError("boom")
    with pytest.raises(RecordingError, match=r"recording.json: no such file") as info:
        open_recording(path)
    assert info.value.path == path / "recording.json" and info.value.frame is None
    assert isinstance(info.value, ViewilError) and isinstance(info.value, ValueError)


def test_not_a_folder(tmp_path):
    with pytest.raises(RecordingError, match="not a folder"):
        open_recording(tmp_path / "missing")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", "not valid JSON"),
        ("[]", "expected a JSON object"),
    ],
)
def test_an_unreadable_sidecar(tmp_path, text, message):
    path = write(tmp_path / "r", n=1)
    (path / "recording.json").write_text(text)
    with pytest.raises(RecordingError, match=message):
        open_recording(path)


def test_nan_in_the_sidecar_is_refused(tmp_path):
    path = write(tmp_path / "r", n=2)
    text = (path / "recording.json").read_text().replace('"depth_scale_m": 0.001', '"depth_scale_m": NaN')
    (path / "recording.json").write_text(text)
    with pytest.raises(RecordingError, match=r"recording.json: not valid JSON: NaN is not a finite number"):
        open_recording(path)


@pytest.mark.parametrize(
    ("changes", "message", "frame"),
    [
        ({"format": "other"}, "format: expected 'viewil-rgbd', got 'other'", None),
        ({"version": 2}, "version: this reader knows version 1, got 2", None),
        ({"version": True}, "version: this reader knows version 1, got True", None),
        ({"intrinsics": None}, "missing field\\(s\\): intrinsics", None),
        ({"intrinsics": {"fx_px": 30.0}}, "intrinsics: expected an object with fx_px, fy_px, cx_px, cy_px", None),
        (
            {"intrinsics": {"fx_px": 0.0, "fy_px": 1.0, "cx_px": 1.0, "cy_px": 1.0}},
            "intrinsics.fx_px: expected a number > 0",
            None,
        ),
        (
            {"intrinsics": {"fx_px": 1.0, "fy_px": 1.0, "cx_px": "a", "cy_px": 1.0}},
            "intrinsics.cx_px: expected a finite number",
            None,
        ),
        ({"times_s": [0.0, 0.1, 0.1]}, r"times_s must be strictly increasing: t\[1\] = 0.1 >= t\[2\] = 0.1", 2),
        ({"times_s": [0.0, 0.1]}, "times_s: expected a list of n_frames = 3 numbers, got 2 values", None),
        ({"times_s": [0.0, None, 0.2]}, r"times_s\[1\]: expected a finite number, got None", None),
        ({"n_frames": 0}, "n_frames: expected an integer >= 1, got 0", None),
        ({"width_px": 32.5}, "width_px: expected an integer >= 1", None),
        ({"depth_scale_m": -0.001}, "depth_scale_m: expected a number > 0", None),
        ({"base_from_camera": [[1, 0, 0]]}, "base_from_camera: expected a 4 x 4 list", None),
        ({"base_from_camera": np.diag([2.0, 1, 1, 1]).tolist()}, "base_from_camera: not a rigid transform", None),
        (
            {"base_from_camera": np.diag([-1.0, 1, 1, 1]).tolist()},
            "base_from_camera: the rotation is a reflection",
            None,
        ),
        ({"provenance": [1]}, "provenance: expected a JSON object", None),
    ],
)
def test_an_inconsistent_sidecar_names_the_field(tmp_path, changes, message, frame):
    path = write(tmp_path / "r")
    rewrite(path, **changes)
    with pytest.raises(RecordingError, match=message) as info:
        open_recording(path)
    assert info.value.path == path / "recording.json"
    assert info.value.frame == frame
    assert str(path / "recording.json") in str(info.value)


def test_a_missing_frame_file_names_the_file_and_frame(tmp_path):
    path = write(tmp_path / "r")
    (path / "color/000001.png").unlink()
    with pytest.raises(RecordingError, match=r"color/000001.png \(frame 1\): missing frame file") as info:
        open_recording(path)
    assert info.value.frame == 1 and info.value.path == path / "color/000001.png"


def test_a_frame_of_the_wrong_size(tmp_path):
    path = write(tmp_path / "r")
    cv2.imwrite(str(path / "depth/000001.png"), np.ones((H, W + 1), np.uint16))
    r = open_recording(path)
    with pytest.raises(
        RecordingError, match=r"depth/000001.png \(frame 1\): image is 33 x 24 \(W x H\), the sidecar says 32 x 24"
    ):
        r.frame(1)


def test_a_depth_png_that_is_not_16_bit(tmp_path):
    path = write(tmp_path / "r")
    cv2.imwrite(str(path / "depth/000000.png"), np.ones((H, W), np.uint8))
    with pytest.raises(RecordingError, match=r"depth/000000.png \(frame 0\): expected a 16-bit single-channel"):
        open_recording(path).depth_m(0)


def test_a_colour_png_that_is_not_rgb(tmp_path):
    path = write(tmp_path / "r")
    cv2.imwrite(str(path / "color/000002.png"), np.ones((H, W), np.uint8))
    with pytest.raises(RecordingError, match=r"color/000002.png \(frame 2\): expected 8-bit RGB"):
        open_recording(path).color(2)


def test_an_empty_frame_file_is_unreadable(tmp_path):
    path = write(tmp_path / "r")
    (path / "color/000000.png").write_bytes(b"")
    with pytest.raises(RecordingError, match=r"color/000000.png \(frame 0\): not a readable PNG"):
        open_recording(path).frame(0)


# the writer ----------------------------------------------------------------------------------------------------------
def test_the_writer_refuses_what_the_format_cannot_hold(tmp_path):
    rgb, depth = np.zeros((H, W, 3), np.uint8), np.ones((H, W))
    w = RecordingWriter(path=tmp_path / "r", camera=camera())
    with pytest.raises(ShapeError, match=r"frame 0: rgb expected \(24, 32, 3\) uint8"):
        w.write(0.0, rgb[:, :-1], depth)
    with pytest.raises(ShapeError, match=r"frame 0: depth_m expected shape \(24, 32\)"):
        w.write(0.0, rgb, depth[:-1])
    with pytest.raises(ShapeError, match="exceeds the 16-bit range"):
        w.write(0.0, rgb, np.full((H, W), 70.0))
    w.write(0.0, rgb, depth)
    with pytest.raises(ShapeError, match="frame 1: time_s must be finite and after the last frame's"):
        w.write(0.0, rgb, depth)
    with pytest.raises(ShapeError, match="time_s must be finite"):
        w.write(float("nan"), rgb, depth)
    w.close()
    w.close()  # safe twice
    with pytest.raises(RecordingError, match="write\\(\\) after close\\(\\)"):
        w.write(1.0, rgb, depth)
    assert len(open_recording(tmp_path / "r")) == 1


def test_the_writer_needs_a_new_folder_valid_settings_and_a_frame(tmp_path):
    write(tmp_path / "r", n=1)
    with pytest.raises(RecordingError, match="already exists and is not an empty folder"):
        RecordingWriter(path=tmp_path / "r", camera=camera())
    with pytest.raises(ShapeError, match="depth_scale_m: expected > 0"):
        RecordingWriter(path=tmp_path / "s", camera=camera(), depth_scale_m=0.0)
    with pytest.raises(ShapeError, match="png_compression"):
        RecordingWriter(path=tmp_path / "s", camera=camera(), png_compression=10)
    with pytest.raises(ValueError, match="Out of range float values are not JSON compliant"):
        RecordingWriter(path=tmp_path / "s", camera=camera(), provenance={"x": float("nan")})
    w = RecordingWriter(path=tmp_path / "e", camera=camera())
    with pytest.raises(RecordingError, match="no frames were written"):
        w.close()


# depth holes -------------------------------------------------------------------------------------------------------
def test_fill_depth_holes_takes_the_nearest_valid_pixel():
    d = np.full((5, 7), np.nan, dtype=np.float32)
    d[2, 0] = 1.0
    d[2, 4] = 2.0
    filled = fill_depth_holes(d, radius_px=2)
    assert filled.dtype == np.float32
    assert filled[2, 1] == 1.0 and filled[2, 3] == 2.0 and filled[2, 5] == 2.0 and filled[2, 6] == 2.0
    assert filled[0, 0] == 1.0  # distance 2 from (2, 0)
    assert filled[2, 2] == 1.0  # equidistant: the tie goes to the first offset in the fixed order (dx = -2 first)
    assert np.isnan(fill_depth_holes(d, radius_px=1)[0, 2])  # nothing within one pixel stays a hole
    assert np.isnan(d[2, 1])  # the input is left as it was
    valid = np.arange(35, dtype=np.float64).reshape(5, 7)
    np.testing.assert_array_equal(fill_depth_holes(valid), valid)  # valid pixels never change
    assert np.isnan(fill_depth_holes(d, radius_px=0)[2, 1])


def test_fill_depth_holes_on_a_recorded_frame_leaves_no_hole_next_to_a_reading(tmp_path):
    frame = open_recording(write(tmp_path / "r", n=1)).frame(0)
    filled = fill_depth_holes(frame.depth_m, radius_px=1)
    assert not np.isnan(filled).any()
    assert filled[3, 4] in {frame.depth_m[r, c] for r in (2, 3, 4) for c in (3, 4, 5) if (r, c) != (3, 4)}


def test_depth_at_reads_the_pixel_or_the_median_of_its_nearest_valid_neighbours():
    d = np.full((6, 6), np.nan)
    d[2, 2] = 1.0
    d[1, 3] = 5.0
    d[3, 3] = 3.0
    got = depth_at(d, np.array([[2.7, 2.2], [3.5, 2.5], [0.0, 5.9], [10.0, 1.0], [np.nan, 1.0]]), radius_px=2)
    assert got[0] == 1.0  # its own reading (column 2, row 2)
    assert got[1] == 3.0  # (3, 2): three readings at distance 1 -> median of 1, 5, 3
    assert np.isnan(got[2])  # (0, 5): nothing within two pixels
    assert np.isnan(got[3]) and np.isnan(got[4])  # outside the image / not finite


def test_the_hole_helpers_check_their_inputs():
    with pytest.raises(ShapeError, match=r"expected shape \(H, W\)"):
        fill_depth_holes(np.zeros(3))
    with pytest.raises(ShapeError, match="radius_px expected an integer >= 0"):
        fill_depth_holes(np.zeros((2, 2)), radius_px=-1)
    with pytest.raises(ShapeError, match=r"pixels expected shape \(N, 2\)"):
        depth_at(np.zeros((2, 2)), np.zeros((2, 3)))


# the segmentation stream (simulator truth) -------------------------------------------------------------------------
LABELS = {1: "hand", 2: "hand_palm", 3: "cup", 4: "orange", 5: "orange"}


def label_images(n: int = 3) -> list[np.ndarray]:
    out = []
    for i in range(n):
        ids = np.zeros((H, W), np.int64)
        ids[2 + i : 8 + i, 3:9] = 3
        ids[10:14, 20:30] = 1
        ids[11:13, 22:26] = 2
        ids[18:22, 0:4] = 4
        ids[18:22, 28:32] = 5
        out.append(ids)
    return out


def write_segmented(path: Path, n: int = 3) -> Path:
    with RecordingWriter(path=path, camera=camera(), segmentation_labels=LABELS) as w:
        for (t, rgb, depth), ids in zip(frames(n), label_images(n), strict=True):
            w.write(t, rgb, depth, ids)
    return path


def test_a_segmentation_stream_reads_back_with_its_labels(tmp_path):
    path = write_segmented(tmp_path / "r")
    assert sidecar(path)["segmentation_labels"] == {str(k): v for k, v in LABELS.items()}
    seg = cv2.imread(str(path / "segmentation/000001.png"), cv2.IMREAD_UNCHANGED)
    assert seg.dtype == np.uint16 and seg.shape == (H, W)
    r = open_recording(path)
    assert r.has_segmentation and dict(r.segmentation_labels) == LABELS
    for frame, ids in zip(r, label_images(), strict=True):
        assert frame.segmentation.dtype == np.uint16
        np.testing.assert_array_equal(frame.segmentation, ids)
        assert dict(frame.segmentation_labels) == LABELS
    with pytest.raises(TypeError):
        r.segmentation_labels[6] = "x"  # read-only


def test_a_recording_without_segmentation_has_none_and_says_so_when_asked(tmp_path):
    r = open_recording(write(tmp_path / "r", n=1))
    frame = r.frame(0)
    assert not r.has_segmentation and frame.segmentation is None and dict(frame.segmentation_labels) == {}
    assert "segmentation_labels" not in sidecar(tmp_path / "r")
    assert not (tmp_path / "r" / "segmentation").exists()
    with pytest.raises(RecordingError, match="no segmentation stream .*made with viewil demo record --labels"):
        r.segmentation(0)


def test_a_missing_segmentation_file_names_the_file_and_frame(tmp_path):
    path = write_segmented(tmp_path / "r")
    (path / "segmentation/000002.png").unlink()
    with pytest.raises(RecordingError, match=r"segmentation/000002.png \(frame 2\): missing frame file"):
        open_recording(path)


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (b"garbage", "not a readable PNG"),
        (np.ones((H, W), np.uint8), "expected a 16-bit single-channel label image"),
        (np.ones((H, W + 2), np.uint16), r"image is 34 x 24 \(W x H\), the sidecar says 32 x 24"),
        (np.full((H, W), 6, np.uint16), r"label id 6 at pixel \(0, 0\) has no name: segmentation_labels names 1..5"),
    ],
)
def test_a_corrupt_segmentation_file_names_the_file_and_frame(tmp_path, image, message):
    path = write_segmented(tmp_path / "r")
    file = path / "segmentation/000001.png"
    if isinstance(image, bytes):
        file.write_bytes(image)
    else:
        cv2.imwrite(str(file), image)
    r = open_recording(path)
    r.frame(0)  # the other frames still read
    with pytest.raises(RecordingError, match=r"segmentation/000001.png \(frame 1\): " + message) as info:
        r.frame(1)
    assert info.value.frame == 1 and info.value.path == file


@pytest.mark.parametrize(
    ("labels", "message"),
    [
        ({}, "expected a non-empty object"),
        ([1, 2], "expected a non-empty object"),
        ({"0": "hand"}, "label id '0' is not an integer in 1-65535"),
        ({"x": "hand"}, "label id 'x' is not an integer"),
        ({"01": "hand"}, "label id '01' is not an integer"),
        ({"1": ""}, "label '1' has the name '', expected a non-empty string"),
        ({"1": "hand", "3": "cup"}, r"label ids must be 1..2, each once, got \[1, 3\]"),
    ],
)
def test_bad_segmentation_labels_in_the_sidecar_are_named(tmp_path, labels, message):
    path = write_segmented(tmp_path / "r")
    rewrite(path, segmentation_labels=labels)
    with pytest.raises(RecordingError, match=f"segmentation_labels: {message}") as info:
        open_recording(path)
    assert info.value.path == path / "recording.json"


def test_the_writer_keeps_labels_and_label_images_together(tmp_path):
    rgb, depth = np.zeros((H, W, 3), np.uint8), np.ones((H, W))
    plain = RecordingWriter(path=tmp_path / "p", camera=camera())
    with pytest.raises(
        ShapeError, match="frame 0: a segmentation was given, but the writer has no segmentation_labels"
    ):
        plain.write(0.0, rgb, depth, np.zeros((H, W), int))
    w = RecordingWriter(path=tmp_path / "s", camera=camera(), segmentation_labels={1: "hand", 2: "cup"})
    with pytest.raises(ShapeError, match="frame 0: segmentation missing: the writer has segmentation_labels"):
        w.write(0.0, rgb, depth)
    with pytest.raises(ShapeError, match=r"segmentation ids must lie in 0..2 \(0: nothing\), got 3..3"):
        w.write(0.0, rgb, depth, np.full((H, W), 3))
    with pytest.raises(ShapeError, match=r"segmentation ids must lie in 0..2"):
        w.write(0.0, rgb, depth, np.full((H, W), -1))
    with pytest.raises(ShapeError, match=r"segmentation expected \(24, 32\) integer ids"):
        w.write(0.0, rgb, depth, np.zeros((H, W)))  # float
    with pytest.raises(ShapeError, match=r"segmentation expected \(24, 32\) integer ids"):
        w.write(0.0, rgb, depth, np.zeros((H, W - 1), int))
    w.write(0.0, rgb, depth, np.ones((H, W), np.uint8))
    w.close()
    assert len(open_recording(tmp_path / "s")) == 1
    with pytest.raises(ShapeError, match="RecordingWriter.segmentation_labels: label ids must be 1..1"):
        RecordingWriter(path=tmp_path / "b", camera=camera(), segmentation_labels={2: "cup"})
    with pytest.raises(ShapeError, match="label id 1 is given twice"):
        RecordingWriter(path=tmp_path / "b", camera=camera(), segmentation_labels={1: "cup", "1": "hand"})


def test_a_frame_crops_every_array_and_keeps_its_labels(tmp_path):
    frame = open_recording(write_segmented(tmp_path / "r")).frame(1)
    crop = frame.crop(2, 3, 10, 9)
    assert (crop.index, crop.time_s, crop.width_px, crop.height_px) == (1, frame.time_s, 8, 6)
    np.testing.assert_array_equal(crop.rgb, frame.rgb[3:9, 2:10])
    np.testing.assert_array_equal(crop.depth_m, frame.depth_m[3:9, 2:10])
    np.testing.assert_array_equal(crop.segmentation, frame.segmentation[3:9, 2:10])
    assert crop.segmentation_labels is frame.segmentation_labels
    crop.rgb[0, 0] = 1
    assert not np.shares_memory(crop.rgb, frame.rgb)  # copies: a detector writing into a crop leaves the frame
    assert open_recording(tmp_path / "r").frame(0).crop(0, 0, W, H).segmentation.shape == (H, W)
    plain = open_recording(write(tmp_path / "p", n=1)).frame(0).crop(0, 0, 4, 4)
    assert plain.segmentation is None
    for box in [(0, 0, 0, 4), (5, 0, 4, 4), (0, 0, W + 1, 4), (-1, 0, 4, 4), (0.5, 0, 4, 4)]:
        with pytest.raises(ShapeError, match="Frame.crop"):
            frame.crop(*box)


def test_a_frame_checks_its_arrays_agree():
    rgb = np.zeros((4, 6, 3), np.uint8)
    with pytest.raises(
        ShapeError, match=r"rgb expected \(H, W, 3\) and depth_m \(H, W\), got \(4, 6, 3\) and \(6, 4\)"
    ):
        Frame(index=0, time_s=0.0, rgb=rgb, depth_m=np.zeros((6, 4)))
    with pytest.raises(ShapeError, match=r"segmentation expected shape \(4, 6\), got \(4, 5\)"):
        Frame(index=0, time_s=0.0, rgb=rgb, depth_m=np.zeros((4, 6)), segmentation=np.zeros((4, 5), np.uint16))
