"""``recording show`` and ``palette pick`` on rendered recordings: detections drawn, HSV ranges picked and merged."""

from __future__ import annotations

import json

import av
import numpy as np
import pytest
from test_vision_images import GLOVE, PALM, RED, canvas, disc, noisy, rect, truth_box
from viewil_capture.palette_pick import merge_palette, pick_hsv, picked_pixels
from viewil_capture.show import draw_detections, frame_detections, make_detectors, write_show_pngs, write_show_video

from view_core.errors import ConfigError
from view_core.model import Camera
from view_core.recording import RecordingWriter, open_recording
from view_core.registry import Registry

W, H = 160, 120
MAGENTA = (200, 40, 160)  # HSV about (158, 204, 200): in no range of the built-in palette but purple's hue
TEAL_GREY = (120, 130, 128)  # saturation about 20: grey


def scene(i: int) -> np.ndarray:
    img = canvas(W, H)
    disc(img, (40.0 + 4 * i, 60.0), 12.0, RED)  # the cup moves right
    rect(img, (100, 30, 130, 60), GLOVE)
    rect(img, (108, 38, 120, 50), PALM)
    return noisy(img, 2.0, seed=i)


def write(path, images: list[np.ndarray]) -> None:
    cam = Camera(
        width_px=W, height_px=H, fx_px=150.0, fy_px=150.0, cx_px=W / 2, cy_px=H / 2, world_from_camera=np.eye(4)
    )
    with RecordingWriter(path=path, camera=cam) as w:
        for i, img in enumerate(images):
            w.write(i / 10, img, np.full((H, W), 0.8))


@pytest.fixture
def recording(tmp_path):
    path = tmp_path / "rec"
    write(path, [scene(i) for i in range(6)])
    return path


def test_detections_per_frame_follow_the_objects(recording):
    hand, objects = make_detectors(hand_detector="marker", object_detector="color")
    dets = list(frame_detections(open_recording(recording), hand, objects))
    assert [d.index for d in dets] == list(range(6))
    for i, d in enumerate(dets):
        assert d.hand is not None and 100 <= d.hand.wrist_px[0] <= 130
        cup = [o for o in d.objects if o.tag == "cup"]
        assert len(cup) == 1 and cup[0].centroid_px[0] == pytest.approx(40.0 + 4 * i, abs=0.5)
        assert json.loads(json.dumps(d.as_dict()))["objects"][0]["tag"] == "cup"


def test_drawing_marks_the_boxes_and_leaves_the_input(recording):
    hand, objects = make_detectors(hand_detector="marker", object_detector="color")
    rec = open_recording(recording)
    det = next(frame_detections(rec, hand, objects, frames=[2]))
    rgb = rec.color(2)
    before = rgb.copy()
    img = draw_detections(rgb, det)
    np.testing.assert_array_equal(rgb, before)
    x0, y0 = (int(v) for v in det.hand.box_px[:2])
    assert tuple(img[y0 + 5, x0]) == (40, 220, 60)  # the hand box's left edge, in the hand colour
    cup = det.objects[0]
    cx0, cy0 = int(cup.box_px[0]), int(cup.box_px[1])
    assert tuple(img[cy0 + 8, cx0]) == (255, 40, 40)


def test_video_and_pngs_are_written(recording, tmp_path):
    hand, objects = make_detectors(hand_detector="marker", object_detector="color")
    seen = []
    n = write_show_video(recording, tmp_path / "show.mp4", hand, objects, on_frame=seen.append)
    assert n == 6 and len(seen) == 6
    with av.open(str(tmp_path / "show.mp4")) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) == 6 and frames[0].shape == (H, W, 3)
    written = write_show_pngs(recording, tmp_path / "f.png", hand, objects, frames=[1, 4])
    assert [p.name for p in written] == ["f_000001.png", "f_000004.png"]
    with pytest.raises(ConfigError, match="a video ends in"):
        write_show_video(recording, tmp_path / "show.gif", hand, objects)


def test_pick_from_a_mask_finds_the_object_with_a_new_palette(tmp_path):
    img = canvas(W, H)
    disc(img, (50.0, 50.0), 15.0, MAGENTA)
    disc(img, (120.0, 80.0), 10.0, RED)
    img = noisy(img, 3.0, seed=7)
    mask = np.zeros((H, W), np.uint8)
    vv, uu = np.mgrid[0:H, 0:W] + 0.5
    mask[(uu - 50) ** 2 + (vv - 50) ** 2 <= 14**2] = 255  # inside the disc, away from its rim
    rng = pick_hsv(picked_pixels(img, mask=mask))
    h0, s0, v0, h1, s1, v1 = rng
    assert h0 <= 158 <= h1 and s0 <= 204 <= s1 and v0 <= 200 <= v1
    palette = tmp_path / "palette.json"
    merge_palette(palette, "mug", rng)
    det = Registry().create("object_detectors", "color", palette_path=str(palette))
    found = det.detect(img)
    assert [d.tag for d in found] == ["mug"]  # the red disc is in no range of this palette
    truth = np.zeros((H, W), bool)
    truth[(uu - 50) ** 2 + (vv - 50) ** 2 <= 15**2] = True
    np.testing.assert_allclose(found[0].box_px, truth_box(truth), atol=1.0)


def test_pick_from_points_merges_and_overlaps_are_refused(tmp_path):
    img = canvas(W, H)
    rect(img, (10, 10, 40, 40), MAGENTA)
    rect(img, (60, 10, 90, 40), RED)
    palette = tmp_path / "palette.json"
    merge_palette(palette, "mug", pick_hsv(picked_pixels(img, points=[(25.0, 25.0)], radius_px=3)))
    merge_palette(palette, "cup", pick_hsv(picked_pixels(img, points=[(70.0, 20.0), (80.0, 30.0)])))
    data = json.loads(palette.read_text())
    assert data["format"] == "viewil-palette" and sorted(data["objects"]) == ["cup", "mug"]
    before = palette.read_text()
    with pytest.raises(ConfigError, match=r"overlap") as err:
        merge_palette(palette, "lid", pick_hsv(picked_pixels(img, points=[(20.0, 20.0)])))  # magenta again
    assert "palette.json" in str(err.value) and ".tmp" not in str(err.value)
    assert palette.read_text() == before and not list(tmp_path.glob("*.tmp.json"))
    merge_palette(palette, "mug", (150, 100, 100, 165, 255, 255), append=True)
    assert len(json.loads(palette.read_text())["objects"]["mug"]["hsv"]) == 2


def test_hue_range_wraps_through_red_and_grey_is_refused():
    # hues 176 and 2 (OpenCV scale): the shortest arc runs through 0
    px = np.array([[220, 10, 40], [220, 30, 10]], np.uint8)
    h0, _, _, h1, _, _ = pick_hsv(px, margin=(2, 10, 10), trim=0.0)
    assert h0 > h1 and h0 >= 170 and h1 <= 10
    with pytest.raises(ConfigError, match="grey"):
        pick_hsv(np.array([TEAL_GREY] * 4, np.uint8))
    with pytest.raises(ValueError, match="outside the"):
        picked_pixels(np.zeros((4, 4, 3), np.uint8), points=[(9.0, 1.0)])
    with pytest.raises(ConfigError, match=".json"):
        merge_palette("p.toml", "x", (0, 0, 0, 1, 1, 1))
