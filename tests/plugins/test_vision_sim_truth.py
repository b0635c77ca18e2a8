"""The sim-truth detectors: the hand and objects read from a frame's segmentation, exactly, and only from one."""

from __future__ import annotations

import numpy as np
import pytest
from viewil_vision import SimTruthHandDetector, SimTruthObjectDetector

from view_core.errors import ConfigError, ShapeError
from view_core.recording import Frame
from view_core.registry import Registry
from view_core.testing import check_plugin
from view_core.testing.synthetic import detector_frames


def frame(ids: np.ndarray, labels: dict[int, str]) -> Frame:
    h, w = ids.shape
    return Frame(
        index=7,
        time_s=0.35,
        rgb=np.zeros((h, w, 3), np.uint8),
        depth_m=np.ones((h, w), np.float32),
        segmentation=ids.astype(np.uint16),
        segmentation_labels=labels,
    )


def edges(mask: np.ndarray) -> list[float]:
    rows, cols = np.nonzero(mask)
    return [cols.min(), rows.min(), cols.max() + 1.0, rows.max() + 1.0]


@pytest.mark.parametrize("family", ["hand_detectors", "object_detectors"])
def test_both_are_registered_as_sim_truth_and_pass_their_checker(family):
    report = check_plugin(Registry(), family, "sim-truth")
    assert report.ok, report.summary()


def test_the_hand_is_the_hand_and_palm_pixels_and_the_wrist_the_palms_centre():
    f = detector_frames()["scene"]
    ids = f.segmentation
    hand = SimTruthHandDetector().detect_frame(f)
    assert hand is not None and hand.score == 1.0 and hand.contact is False
    np.testing.assert_array_equal(hand.box_px, edges((ids == 1) | (ids == 2)))
    x0, y0, x1, y1 = edges(ids == 2)  # the disc, partly hidden by the cup: its outline's centre, not its centroid
    np.testing.assert_allclose(hand.wrist_px, [(x0 + x1) / 2, (y0 + y1) / 2])


def test_without_a_palm_in_view_the_wrist_is_the_hands_box_centre():
    f = detector_frames()["edge"]  # the hand's rectangle only, cut by the bottom border
    hand = SimTruthHandDetector().detect_frame(f)
    assert hand is not None
    np.testing.assert_array_equal(hand.box_px, [30.0, 100.0, 50.0, 120.0])
    np.testing.assert_allclose(hand.wrist_px, [40.0, 110.0])


def test_no_hand_pixels_or_too_few_is_no_hand():
    assert SimTruthHandDetector().detect_frame(detector_frames()["black"]) is None
    ids = np.zeros((10, 12), int)
    ids[2, 3:5] = 2
    labels = {1: "hand", 2: "hand_palm", 3: "cup"}
    assert SimTruthHandDetector(min_area_px=3).detect_frame(frame(ids, labels)) is None
    assert SimTruthHandDetector(min_area_px=2).detect_frame(frame(ids, labels)) is not None


def test_objects_are_every_labelled_id_but_the_hands_most_pixels_first():
    ids = np.zeros((20, 30), int)
    ids[1:4, 1:4] = 3  # an orange thing, 9 px
    ids[10:15, 20:28] = 4  # another orange thing, 40 px
    ids[5:7, 5:7] = 5  # the cup, 4 px
    ids[0:2, 25:30] = 1  # the hand: not an object
    labels = {1: "hand", 2: "hand_palm", 3: "orange", 4: "orange", 5: "cup", 6: "blue"}  # blue: not in view
    found = SimTruthObjectDetector().detect_frame(frame(ids, labels))
    assert [d.tag for d in found] == ["orange", "orange", "cup"]
    assert all(d.score == 1.0 for d in found)
    big = found[0]
    np.testing.assert_array_equal(big.mask, ids == 4)
    np.testing.assert_array_equal(big.box_px, [20.0, 10.0, 28.0, 15.0])
    np.testing.assert_allclose(big.centroid_px, [24.0, 12.5])  # pixel centres: columns 20-27, rows 10-14
    assert [d.tag for d in SimTruthObjectDetector(min_area_px=5).detect_frame(frame(ids, labels))] == ["orange"] * 2


def test_on_a_crop_the_pixels_are_the_crops():
    f = detector_frames()["scene"]
    crop = f.crop(40, 30, 80, 90)
    cups = [d for d in SimTruthObjectDetector().detect_frame(crop) if d.tag == "cup"]
    assert len(cups) == 1
    np.testing.assert_array_equal(cups[0].box_px, [52 - 40, 40 - 30, 72 - 40, 70 - 30])
    assert cups[0].mask.shape == (60, 40)


def test_an_rgb_image_or_a_frame_without_segmentation_is_refused_with_the_reason():
    rgb = detector_frames()["scene"].rgb
    for detector in (SimTruthHandDetector(), SimTruthObjectDetector()):
        with pytest.raises(ConfigError, match=r"detect_frame\(frame\) with a frame of a simulated recording"):
            detector.detect(rgb)
        real = Frame(index=3, time_s=0.1, rgb=rgb, depth_m=np.ones(rgb.shape[:2], np.float32))
        with pytest.raises(ConfigError, match="frame 3 has no segmentation: .* viewil demo record --labels"):
            detector.detect_frame(real)


def test_a_segmentation_that_is_not_ids_is_refused():
    rgb = np.zeros((4, 4, 3), np.uint8)
    ids = np.full((4, 4), -1, np.int32)
    bad = Frame(index=0, time_s=0.0, rgb=rgb, depth_m=np.ones((4, 4)), segmentation=ids, segmentation_labels={1: "x"})
    with pytest.raises(ShapeError, match="segmentation expected"):
        SimTruthHandDetector().detect_frame(bad)
