"""TUM RGB-D folders into viewil-rgbd recordings: pairing, exact depth, intrinsics convention, errors naming files."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest
from viewil_capture.common import CaptureWarning
from viewil_capture.tum import Intrinsics, associate, import_tum

from view_core.errors import ConfigError, RecordingError
from view_core.recording import open_recording

W, H = 40, 30
T0 = 1305031102.175304
INTR = Intrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5)  # the TUM default intrinsics


def rgb_of(i: int) -> np.ndarray:
    img = np.zeros((H, W, 3), np.uint8)
    img[:, :, 0] = 20 * i
    img[:, :, 1] = np.arange(W, dtype=np.uint8)[None, :]
    img[:, :, 2] = 200
    return img


def depth_of(i: int) -> np.ndarray:
    raw = np.full((H, W), 5000 + 13 * i, np.uint16)  # 1.0 m + 2.6 mm per frame: not a whole number of millimetres
    raw[3, 4] = 0  # a hole
    return raw


def make_tum(root, n: int = 5, *, extra_rgb: bool = True) -> None:
    """n frames, depth 4 ms after colour; with ``extra_rgb`` one more colour frame with no depth near it."""
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    rgb_lines = ["# color images", "# file: 'test'", "# timestamp filename"]
    depth_lines = ["# depth maps", "# timestamp filename"]
    for i in range(n):
        t = T0 + 0.033 * i
        cv2.imwrite(str(root / f"rgb/{t:.6f}.png"), cv2.cvtColor(rgb_of(i), cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(root / f"depth/{t + 0.004:.6f}.png"), depth_of(i))
        rgb_lines.append(f"{t:.6f} rgb/{t:.6f}.png")
        depth_lines.append(f"{t + 0.004:.6f} depth/{t + 0.004:.6f}.png")
    if extra_rgb:
        t = T0 + 0.033 * n + 0.5
        cv2.imwrite(str(root / f"rgb/{t:.6f}.png"), cv2.cvtColor(rgb_of(n), cv2.COLOR_RGB2BGR))
        rgb_lines.append(f"{t:.6f} rgb/{t:.6f}.png")
    (root / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (root / "depth.txt").write_text("\n".join(depth_lines) + "\n")


def test_import_pairs_by_time_and_keeps_depth_exactly(tmp_path):
    make_tum(tmp_path / "tum")
    with pytest.warns(CaptureWarning) as caught:
        summary = import_tum(tmp_path / "tum", tmp_path / "out", intrinsics=INTR)
    messages = " | ".join(str(w.message) for w in caught)
    assert "identity" in messages and "1 colour frames had no depth frame" in messages
    assert (summary.n_frames, summary.dropped) == (5, 1)
    rec = open_recording(tmp_path / "out")
    assert len(rec) == 5 and rec.depth_scale_m == pytest.approx(1 / 5000)
    np.testing.assert_allclose(rec.times_s, 0.033 * np.arange(5), atol=1e-6)
    # OpenCV's convention (pixel centre at 0) moved to viewil's (at 0.5)
    assert (rec.camera.fx_px, rec.camera.cx_px, rec.camera.cy_px) == (525.0, 320.0, 240.0)
    np.testing.assert_array_equal(rec.camera.world_from_camera, np.eye(4))
    for i in range(5):
        frame = rec.frame(i)
        np.testing.assert_array_equal(frame.rgb, rgb_of(i))
        raw = depth_of(i)
        assert np.isnan(frame.depth_m[3, 4])
        valid = raw != 0
        np.testing.assert_allclose(frame.depth_m[valid], raw[valid] / 5000.0, rtol=1e-6)
    prov = rec.provenance
    assert prov["importer"] == "viewil_capture.tum" and prov["unpaired_rgb_frames"] == 1


def test_associations_file_and_given_extrinsics(tmp_path):
    make_tum(tmp_path / "tum", 3, extra_rgb=False)
    rgb = [ln.split() for ln in (tmp_path / "tum/rgb.txt").read_text().splitlines() if not ln.startswith("#")]
    dep = [ln.split() for ln in (tmp_path / "tum/depth.txt").read_text().splitlines() if not ln.startswith("#")]
    assoc = tmp_path / "assoc.txt"
    # frames 0 and 2 only, as associate.py would write them
    assoc.write_text("".join(f"{rgb[i][0]} {rgb[i][1]} {dep[i][0]} {dep[i][1]}\n" for i in (0, 2)))
    T = np.eye(4)
    T[:3, 3] = (0.1, 0.2, 0.9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning: extrinsics are given and every listed pair is used
        summary = import_tum(
            tmp_path / "tum", tmp_path / "out", intrinsics=INTR, base_from_camera=T, associations=assoc
        )
    rec = open_recording(tmp_path / "out")
    assert summary.n_frames == 2 and summary.dropped == 0
    np.testing.assert_array_equal(rec.color(1), rgb_of(2))
    np.testing.assert_allclose(rec.times_s, [0.0, 0.066], atol=1e-6)
    np.testing.assert_array_equal(rec.camera.world_from_camera, T)


def test_associate_is_one_to_one_within_the_tolerance():
    rgb = np.array([0.0, 0.030, 0.060, 0.500])
    depth = np.array([0.001, 0.012, 0.031, 0.075])
    # 0.012 is nearer to 0.0 than to 0.030 but 0.001 is nearer still; 0.060 pairs with 0.075 (15 ms); 0.5 with none
    assert associate(rgb, depth, 0.02) == [(0, 0), (1, 2), (2, 3)]
    assert associate(rgb, depth, 0.005) == [(0, 0), (1, 2)]
    assert associate(rgb, np.array([]), 0.02) == []


def test_errors_name_the_file_and_frame(tmp_path):
    make_tum(tmp_path / "tum", 3, extra_rgb=False)
    missing = sorted((tmp_path / "tum/depth").iterdir())[1]
    missing.unlink()
    with pytest.raises(RecordingError, match=rf"{missing.name} \(frame 1\): no such file"):
        import_tum(tmp_path / "tum", tmp_path / "out", intrinsics=INTR, base_from_camera=np.eye(4))
    make_tum(tmp_path / "tum2", 3, extra_rgb=False)
    bad = sorted((tmp_path / "tum2/depth").iterdir())[2]
    cv2.imwrite(str(bad), np.zeros((H, W, 3), np.uint8))  # an 8-bit colour image where 16-bit depth belongs
    with pytest.raises(RecordingError, match=rf"{bad.name} \(frame 2\): expected a 16-bit single-channel"):
        import_tum(tmp_path / "tum2", tmp_path / "out2", intrinsics=INTR, base_from_camera=np.eye(4))
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match=r"rgb.txt: no such file: not a TUM RGB-D folder"):
        import_tum(tmp_path / "empty", tmp_path / "out3", intrinsics=INTR)
    (tmp_path / "empty/rgb.txt").write_text("1.0\n")
    (tmp_path / "empty/depth.txt").write_text("")
    with pytest.raises(RecordingError, match=r"rgb.txt: line 1: expected 2 fields"):
        import_tum(tmp_path / "empty", tmp_path / "out3", intrinsics=INTR)


def test_intrinsics_are_checked(tmp_path):
    with pytest.raises(ConfigError, match="fx and fy must be > 0"):
        Intrinsics(fx=0.0, fy=500.0, cx=1.0, cy=1.0)
    path = tmp_path / "k.json"
    path.write_text('{"fx": 500, "fy": 500, "cx": 320, "cy": 240, "k1": 0.1}')
    with pytest.raises(ConfigError, match=r"k.json: expected exactly the keys cx, cy, fx, fy"):
        Intrinsics.load(path)
    path.write_text('{"fx": 500, "fy": 501, "cx": 320, "cy": 240}')
    assert Intrinsics.load(path) == Intrinsics(fx=500, fy=501, cx=320, cy=240)
