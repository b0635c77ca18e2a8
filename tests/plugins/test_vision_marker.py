"""The ``marker`` hand detector on rendered images: box, wrist, score, rules and parameters."""

from __future__ import annotations

import numpy as np
import pytest
from test_vision_images import GLOVE, PALM, RED, SKIN, canvas, disc, noisy, rect, truth_box, truth_centroid
from viewil_vision import MarkerHandDetector

from view_core.errors import ConfigError
from view_core.interfaces import HandDetection
from view_core.registry import Registry


def test_a_glove_gives_its_box_centroid_and_a_high_score():
    img = rect(canvas(), (100, 50, 160, 130), GLOVE)
    hand = MarkerHandDetector().detect(img)
    assert isinstance(hand, HandDetection)
    np.testing.assert_array_equal(hand.box_px, [100, 50, 160, 130])
    np.testing.assert_allclose(hand.wrist_px, [130.0, 90.0])  # centroid of columns 100-159, rows 50-129
    assert hand.contact is False
    assert 0.95 < hand.score <= 1.0  # a full rectangle: fill 1, area 4800 >> min_area_px


def test_no_glove_no_hand():
    detector = MarkerHandDetector()
    assert detector.detect(canvas()) is None
    assert detector.detect(np.zeros((480, 640, 3), np.uint8)) is None
    skin = rect(canvas(), (100, 100, 200, 200), SKIN)  # a bare hand is not the marker
    assert detector.detect(skin) is None
    assert detector.detect(rect(canvas(), (10, 10, 17, 17), GLOVE)) is None  # 49 px < min_area_px 60


def test_a_glove_under_noise_is_found_within_a_pixel():
    truth = disc(canvas(), (321.3, 207.8), 25.0, GLOVE)
    mask = np.all(truth == GLOVE, axis=2)
    hand = MarkerHandDetector().detect(noisy(truth, 12.0, seed=3))
    assert hand is not None
    assert np.max(np.abs(hand.box_px - truth_box(mask))) <= 1.0
    assert np.linalg.norm(hand.wrist_px - truth_centroid(mask)) <= 0.5
    np.testing.assert_allclose(hand.wrist_px, [321.3, 207.8], atol=0.5)


def test_a_glove_cut_by_an_object_in_front_is_one_hand():
    img = rect(canvas(), (200, 200, 260, 300), GLOVE)
    rect(img, (225, 150, 233, 350), RED)  # an 8 px wide object across the glove
    hand = MarkerHandDetector().detect(img)
    assert hand is not None
    np.testing.assert_array_equal(hand.box_px, [200, 200, 260, 300])
    visible = np.all(img == GLOVE, axis=2)
    np.testing.assert_allclose(hand.wrist_px, truth_centroid(visible))


def test_the_palm_rule_puts_the_wrist_at_the_palm_patch_centre_behind_what_it_holds():
    img = rect(canvas(), (200, 200, 300, 280), GLOVE)  # fingers and back of the glove
    rect(img, (220, 210, 280, 270), PALM)  # the palm patch, centre (250, 240)
    hand = MarkerHandDetector().detect(img)
    assert hand is not None
    np.testing.assert_array_equal(hand.box_px, [200, 200, 300, 280])  # the patch is part of the hand
    np.testing.assert_allclose(hand.wrist_px, [250.0, 240.0])
    # a cup held in front hides the patch's centre and most of its lower half: the centroid of the visible patch
    # moves up and to the left, the box of its outer edges does not
    rect(img, (235, 228, 285, 300), RED)
    hand = MarkerHandDetector().detect(img)
    assert hand is not None
    np.testing.assert_allclose(hand.wrist_px, [250.0, 240.0])
    visible = np.all(img == PALM, axis=2)
    assert np.linalg.norm(truth_centroid(visible) - [250.0, 240.0]) > 10
    # the centroid rule keeps the whole blob's centroid, fingers included
    whole = MarkerHandDetector(wrist_rule="centroid").detect(img)
    assert whole is not None and np.linalg.norm(whole.wrist_px - [250.0, 240.0]) > 5


def test_the_largest_glove_blob_is_the_hand():
    img = rect(canvas(), (400, 300, 480, 380), GLOVE)
    rect(img, (20, 20, 32, 32), GLOVE)  # a green speck far away
    hand = MarkerHandDetector().detect(img)
    assert hand is not None
    np.testing.assert_array_equal(hand.box_px, [400, 300, 480, 380])


@pytest.mark.parametrize(
    ("box", "wrist"),
    [
        ((300, 380, 330, 470), (315.0, 463.75)),  # arm from the bottom: the lower end; band 15% of 90 rows
        ((10, 200, 110, 230), (17.5, 215.0)),  # arm from the left: the left end
    ],
)
def test_the_arm_end_rule_puts_the_wrist_at_the_end_nearest_the_border(box, wrist):
    img = rect(canvas(), box, GLOVE)
    hand = MarkerHandDetector(wrist_rule="arm-end", wrist_band=0.15).detect(img)
    assert hand is not None
    np.testing.assert_allclose(hand.wrist_px, wrist, atol=1.0)
    centroid = MarkerHandDetector().detect(img)
    assert centroid is not None
    np.testing.assert_allclose(centroid.wrist_px, [(box[0] + box[2]) / 2, (box[1] + box[3]) / 2])


def test_a_red_glove_with_a_hue_range_that_wraps():
    img = rect(canvas(), (50, 60, 90, 120), RED)
    default = MarkerHandDetector()
    assert default.detect(img) is None
    red = MarkerHandDetector(hsv_ranges=[[172, 120, 50, 8, 255, 255]])  # a TOML array of arrays
    hand = red.detect(img)
    assert hand is not None
    np.testing.assert_array_equal(hand.box_px, [50, 60, 90, 120])
    two = MarkerHandDetector(hsv_ranges=((172, 120, 50, 179, 255, 255), (0, 120, 50, 8, 255, 255)))
    assert two.detect(img) is not None


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"hsv_ranges": [[0, 0, 0, 200, 255, 255]]}, "h bounds must lie in 0-179"),
        ({"hsv_ranges": [[0, 200, 0, 10, 100, 255]]}, "s_min 200 > s_max 100"),
        ({"hsv_ranges": [[0, 0, 0]]}, "expected six integers"),
        ({"hsv_ranges": []}, "hsv_ranges"),
        ({"min_area_px": 0}, "min_area_px"),
        ({"wrist_rule": "tip"}, "wrist_rule"),
        ({"colour": 1}, "unknown parameter"),
    ],
)
def test_bad_parameters_name_the_field(params, message):
    with pytest.raises(ConfigError, match=message):
        MarkerHandDetector(**params)


def test_the_registry_builds_it_by_name_and_it_refuses_a_bad_image():
    detector = Registry().create("hand_detectors", "marker", min_area_px=100)
    assert isinstance(detector, MarkerHandDetector) and detector.params.min_area_px == 100
    with pytest.raises(ValueError, match=r"rgb expected \(H, W, 3\) uint8"):
        detector.detect(np.zeros((4, 4), np.uint8))
