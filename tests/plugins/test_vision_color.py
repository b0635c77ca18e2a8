"""The ``color`` object detector on rendered images: names, boxes, masks, centroids, occlusion, distractors, noise."""

from __future__ import annotations

import numpy as np
import pytest
from test_vision_images import (
    BLUE,
    GLOVE,
    ORANGE,
    PURPLE,
    RED,
    SKIN,
    YELLOW,
    canvas,
    disc,
    noisy,
    rect,
    truth_box,
    truth_centroid,
)
from viewil_vision import DEFAULT_PALETTE, ColorObjectDetector, MarkerHandDetector

from view_core.errors import ConfigError
from view_core.interfaces import ObjectDetection
from view_core.registry import Registry


def scene() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A cup, four distractors (orange touching the cup: the nearest hue) and a skin-toned arm."""
    img = canvas()
    rect(img, (300, 200, 340, 260), RED)
    rect(img, (340, 215, 380, 255), ORANGE)  # touching the cup's right side
    rect(img, (60, 60, 110, 90), YELLOW)
    disc(img, (500.0, 380.0), 30.0, BLUE)
    rect(img, (520, 40, 560, 120), PURPLE)
    rect(img, (150, 300, 260, 340), SKIN)
    masks = {
        name: np.all(img == rgb, axis=2)
        for name, rgb in [("cup", RED), ("orange", ORANGE), ("yellow", YELLOW), ("blue", BLUE), ("purple", PURPLE)]
    }
    return img, masks


def by_tag(detections: list[ObjectDetection]) -> dict[str, ObjectDetection]:
    tags = [d.tag for d in detections]
    assert len(tags) == len(set(tags)), tags
    return {d.tag: d for d in detections}


def test_every_palette_object_with_its_box_mask_and_centroid():
    img, masks = scene()
    found = ColorObjectDetector().detect(img)
    scores = [d.score for d in found]
    assert scores == sorted(scores, reverse=True)
    got = by_tag(found)
    assert set(got) == set(masks)
    for name, mask in masks.items():
        d = got[name]
        np.testing.assert_array_equal(d.box_px, truth_box(mask))
        assert d.mask is not None and d.centroid_px is not None
        np.testing.assert_array_equal(d.mask, mask)
        np.testing.assert_allclose(d.centroid_px, truth_centroid(mask))
        assert 0.0 < d.score <= 1.0
    np.testing.assert_allclose(got["cup"].centroid_px, [320.0, 230.0])
    np.testing.assert_allclose(got["blue"].centroid_px, [500.0, 380.0], atol=1e-9)
    assert got["cup"].score > got["blue"].score  # a full rectangle fills its box; a disc does not (pi/4)


def test_an_empty_or_grey_image_gives_nothing():
    detector = ColorObjectDetector()
    assert detector.detect(np.zeros((480, 640, 3), np.uint8)) == []
    assert detector.detect(canvas()) == []
    assert detector.detect(rect(canvas(), (10, 10, 200, 200), SKIN)) == []


def test_a_hand_in_front_of_the_cup():
    img = rect(canvas(), (300, 200, 340, 260), RED)
    rect(img, (320, 170, 380, 215), GLOVE)  # the glove covers the cup's top-right corner
    cup = by_tag(ColorObjectDetector().detect(img))["cup"]
    visible = np.all(img == RED, axis=2)
    np.testing.assert_array_equal(cup.box_px, [300, 200, 340, 260])
    np.testing.assert_allclose(cup.centroid_px, truth_centroid(visible))
    hand = MarkerHandDetector().detect(img)
    assert hand is not None
    np.testing.assert_array_equal(hand.box_px, [320, 170, 380, 215])


def test_a_finger_across_the_cup_leaves_one_cup():
    img = rect(canvas(), (300, 200, 340, 260), RED)
    rect(img, (290, 230, 350, 240), GLOVE)  # a 10 px finger across the whole cup: two red pieces
    found = ColorObjectDetector().detect(img)
    assert [d.tag for d in found] == ["cup"]
    np.testing.assert_array_equal(found[0].box_px, [300, 200, 340, 260])
    visible = np.all(img == RED, axis=2)
    np.testing.assert_allclose(found[0].centroid_px, truth_centroid(visible))
    apart = ColorObjectDetector(merge_gap_px=5).detect(img)  # pieces more than 5 px apart: the larger one
    np.testing.assert_array_equal(apart[0].box_px, [300, 200, 340, 230])
    assert [d.tag for d in apart] == ["cup"]


def test_distractors_of_similar_hue_keep_their_own_names():
    img = canvas()
    rect(img, (100, 100, 140, 160), RED)
    rect(img, (141, 100, 181, 160), ORANGE)  # 1 px apart
    shaded = (120, 12, 12)  # the cup in shadow: same hue, lower value
    rect(img, (400, 100, 440, 160), shaded)
    got = ColorObjectDetector(max_per_name=3).detect(img)
    cups = sorted((d for d in got if d.tag == "cup"), key=lambda d: d.box_px[0])
    assert [c.box_px.tolist() for c in cups] == [[100, 100, 140, 160], [400, 100, 440, 160]]
    oranges = [d for d in got if d.tag == "orange"]
    assert [o.box_px.tolist() for o in oranges] == [[141, 100, 181, 160]]


def test_noise_moves_boxes_and_centroids_by_at_most_a_pixel_or_two():
    img, masks = scene()
    for seed in range(3):
        got = by_tag(ColorObjectDetector().detect(noisy(img, 10.0, seed=seed)))
        assert set(got) == set(masks), seed
        for name, mask in masks.items():
            d = got[name]
            assert np.max(np.abs(d.box_px - truth_box(mask))) <= 2.0, (seed, name, d.box_px)
            assert d.centroid_px is not None
            assert np.linalg.norm(d.centroid_px - truth_centroid(mask)) <= 1.0, (seed, name)


def test_the_simulated_cup_is_the_cup_under_shading():
    base = np.array([0.85, 0.08, 0.08]) * 255
    for light in (0.35, 0.6, 1.0):
        rgb = tuple(int(v) for v in np.round(base * light))
        img = disc(canvas(), (320.0, 240.0), 20.0, rgb)
        got = ColorObjectDetector().detect(img)
        assert [d.tag for d in got] == ["cup"], (light, rgb)


def test_max_per_name_and_min_area():
    img = rect(canvas(), (10, 10, 50, 50), RED)
    rect(img, (200, 200, 220, 220), RED)
    rect(img, (400, 400, 405, 405), RED)  # 25 px < min_area_px 30
    assert len(ColorObjectDetector().detect(img)) == 1
    two = ColorObjectDetector(max_per_name=5).detect(img)
    assert [d.box_px.tolist() for d in two] == [[10, 10, 50, 50], [200, 200, 220, 220]]
    assert len(ColorObjectDetector(max_per_name=5, min_area_px=20).detect(img)) == 3


def test_a_palette_file_sets_the_names(tmp_path):
    path = tmp_path / "lab.toml"
    path.write_text("[objects.mug]\nhsv = [[100, 120, 50, 130, 255, 255]]\n")
    img = disc(canvas(), (100.0, 100.0), 15.0, BLUE)
    rect(img, (300, 300, 340, 340), RED)
    detector = ColorObjectDetector(palette_path=str(path))
    assert list(detector.palette) == ["mug"]
    assert [d.tag for d in detector.detect(img)] == ["mug"]
    with pytest.raises(ConfigError, match="no-such.json: cannot read the palette"):
        ColorObjectDetector(palette_path=str(tmp_path / "no-such.json"))


def test_the_default_palette_and_the_registry():
    assert set(DEFAULT_PALETTE) == {"cup", "orange", "yellow", "blue", "purple"}
    detector = Registry().create("object_detectors", "color", max_per_name=2)
    assert isinstance(detector, ColorObjectDetector) and detector.params.max_per_name == 2
    with pytest.raises(ConfigError, match="max_per_name"):
        ColorObjectDetector(max_per_name=0)
    with pytest.raises(ValueError, match=r"rgb expected \(H, W, 3\) uint8"):
        detector.detect(np.zeros((4, 4, 3), np.float32))
