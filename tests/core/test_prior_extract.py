"""Prior extraction (Algorithm 2) on small rendered RGB-D recordings: a green glove moves a red cup among distractors.

The scene (``write_scene``) is drawn with numpy through a camera looking straight down at a table 1 m below it: flat
discs of known colour at known heights, so the truth (wrist path, cup track, contact frames) is known exactly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from view_core.errors import ConfigError, RecordingError, ShapeError
from view_core.interfaces import ObjectDetection, ObjectDetector
from view_core.model import Camera
from view_core.prior_extract import (
    PriorExtraction,
    PriorExtractionConfig,
    anchor_boxes,
    back_surface_depth,
    behind_surface,
    contact_from_gaps,
    extract_prior,
    interpolate_missing,
    visible_width_m,
)
from view_core.recording import RecordingWriter

W, H = 160, 120
FPS = 20.0
GREY = (110, 110, 110)
GLOVE = (40, 180, 60)  # inside the marker detector's default green
RED = (217, 20, 20)  # the color palette's cup
ORANGE = (230, 110, 20)
YELLOW = (220, 200, 30)
BLUE = (30, 60, 200)
GLOVE_R_M = 0.04
CUP_R_M, CUP_H_M = 0.03, 0.08
# the flat glove disc's truth is its visible surface: no palm thickness behind it; the scripted hand holds the cup
# still for 3 frames before lifting it and after setting it down, which truth counts as contact: grip timing
SURFACE = PriorExtractionConfig(object_depth_rule="surface", palm_depth_m=0.0, contact_timing="grip")
BOX_R_M, BOX_H_M = 0.03, 0.06
WRIST_Z_M = 0.10
GRIP_OFFSET_M = np.array([-0.055, 0.0, WRIST_Z_M - CUP_H_M])  # the wrist beside the cup's top, holding its side
CUP_START = np.array([0.40, 0.10, 0.0])
CUP_GOAL = np.array([0.62, -0.12, 0.0])
DISTRACTORS = {"orange": ((0.30, 0.25), ORANGE), "yellow": ((0.72, -0.22), YELLOW), "blue": ((0.45, -0.28), BLUE)}


def camera() -> Camera:
    T = np.eye(4)
    T[:3, :3] = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]  # looking straight down, image x along base x
    T[:3, 3] = [0.5, 0.0, 1.0]
    return Camera(width_px=W, height_px=H, fx_px=150.0, fy_px=150.0, cx_px=80.0, cy_px=60.0, world_from_camera=T)


def smooth(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return 3 * u * u - 2 * u * u * u


def script(*, occlude: bool = True, grasp: bool = True) -> dict[str, Any]:
    """The truth, frame by frame: wrist (N, 3), cup base (N, 3), contact (N,), the frames the cup is hidden in."""
    start = np.array([0.35, 0.25, WRIST_Z_M])  # hovering beside the orange distractor
    grasp_at = CUP_START + np.array([0, 0, CUP_H_M]) + GRIP_OFFSET_M
    end = np.array([0.80, 0.05, 0.22])
    wrist, cup, contact, hidden = [], [], [], []

    def frame(w: np.ndarray, c: np.ndarray, touching: bool, hide: bool = False) -> None:
        wrist.append(np.asarray(w, dtype=float))
        cup.append(np.asarray(c, dtype=float))
        contact.append(touching)
        hidden.append(hide)

    for _ in range(3):
        frame(start, CUP_START, False)
    for k in range(12):
        frame(start + smooth((k + 1) / 12) * (grasp_at - start), CUP_START, k == 11 and grasp)
    if not grasp:  # the hand comes close and leaves without moving the cup
        for k in range(12):
            frame(grasp_at + smooth((k + 1) / 12) * (end - grasp_at), CUP_START, False)
        return {"wrist": np.array(wrist), "cup": np.array(cup), "contact": np.array(contact), "hidden": hidden}
    for _ in range(3):
        frame(grasp_at, CUP_START, True)
    for k in range(16):
        u = smooth((k + 1) / 16)
        c = CUP_START + u * (CUP_GOAL - CUP_START) + np.array([0, 0, 0.05 * np.sin(np.pi * u)])
        # mid-carry the hand slides over the cup and hides it (frames 24-27), then back to the side
        f = float(np.clip(abs(k - 7.5) - 1.5, 0.0, 2.0) / 2.0) if occlude else 1.0
        off = np.array([GRIP_OFFSET_M[0] * f, 0.0, GRIP_OFFSET_M[2]])
        frame(c + np.array([0, 0, CUP_H_M]) + off, c, True, hide=f == 0.0)
    place = wrist[-1]
    for _ in range(3):
        frame(place, CUP_GOAL, True)
    for k in range(12):
        frame(place + smooth((k + 1) / 12) * (end - place), CUP_GOAL, False)
    for _ in range(2):
        frame(end, CUP_GOAL, False)
    return {"wrist": np.array(wrist), "cup": np.array(cup), "contact": np.array(contact), "hidden": hidden}


def render(cam: Camera, discs: list[tuple[np.ndarray, float, tuple[int, int, int]]]) -> tuple[np.ndarray, np.ndarray]:
    """Discs (centre (3,) of the top face, radius m, colour) seen from above; nearer ones drawn over farther ones.

    The camera looks straight down with fx = fy, so a horizontal disc at depth d is the pixel disc of radius
    fx * r / d around its centre's projection (pixel centres at (u + 0.5, v + 0.5)).
    """
    rgb = np.empty((H, W, 3), dtype=np.uint8)
    rgb[:] = GREY
    depth = np.full((H, W), float(cam.world_from_camera[2, 3]))  # the table, z = 0
    vv, uu = np.mgrid[0:H, 0:W] + 0.5
    for centre, radius, colour in sorted(discs, key=lambda d: float(d[0][2])):
        d = float(cam.depth(centre[None, :])[0])
        uc, vc = cam.project(centre[None, :])[0]
        inside = (uu - uc) ** 2 + (vv - vc) ** 2 <= (cam.fx_px * radius / d) ** 2
        rgb[inside] = colour
        depth[inside] = d
    depth.reshape(-1)[::37] = np.nan  # sensor holes, filled by depth_at's neighbourhood rule
    return rgb, depth


def write_scene(path: Path, *, glove: bool = True, drop_hand: tuple[int, ...] = (44,), **kw: Any) -> dict[str, Any]:
    """Write the recording to ``path``; returns the truth (base frame) and the camera."""
    cam = camera()
    truth = script(**kw)
    truth["cup_px"] = []  # visible cup pixels per frame
    with RecordingWriter(
        path=path, camera=cam, provenance={"source": "test_prior_extract"}, png_compression=1
    ) as writer:
        for i, (w, c) in enumerate(zip(truth["wrist"], truth["cup"], strict=True)):
            discs = [(np.array([x, y, BOX_H_M]), BOX_R_M, colour) for (x, y), colour in DISTRACTORS.values()]
            discs.append((c + np.array([0, 0, CUP_H_M]), CUP_R_M, RED))
            if glove and i not in drop_hand:
                discs.append((w, GLOVE_R_M, GLOVE))
            rgb, depth = render(cam, discs)
            truth["cup_px"].append(int(np.all(rgb == RED, axis=2).sum()))
            writer.write(i / FPS, rgb, depth)
    truth["camera"] = cam
    return truth


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], PriorExtraction]:
    path = tmp_path_factory.mktemp("prior") / "demo"
    truth = write_scene(path)
    # this synthetic camera looks straight down on the cup's flat top and the truth is that top face's centre, a
    # visible surface: the "surface" depth rule fits it (the default, centre_behind_surface, is for round objects)
    return path, truth, extract_prior(path, config=SURFACE)


# the whole extraction -------------------------------------------------------------------------------------------------
def test_the_tag_is_the_cup_despite_distractors(scene):
    _, _, res = scene
    assert res.tag == "cup"
    others = {k: v for k, v in res.tag_counts.items() if k != "cup"}
    assert res.tag_counts["cup"] > max(others.values(), default=0)
    assert [c.name for c in res.contacts] == ["cup"]  # the orange the hand starts beside never moved


def test_the_wrist_track_matches_the_rendered_one(scene):
    _, truth, res = scene
    seen = ~res.hand_missing
    err = np.linalg.norm(res.prior.hand.positions_m - truth["wrist"], axis=1)
    # one pixel is ~6 mm at this depth and the centroid averages many: 1 cm is a generous bound
    assert err[seen].max() < 0.01, err
    # the frame without a glove is flagged and interpolated between its neighbours, not dropped
    np.testing.assert_array_equal(np.flatnonzero(res.hand_missing), [44])
    assert len(res.prior) == len(truth["wrist"])
    assert err[44] < 0.02


def test_contact_on_and_off_within_two_frames(scene):
    _, truth, res = scene
    on = np.flatnonzero(res.prior.hand.contact)
    true_on = np.flatnonzero(truth["contact"])
    assert on.size and np.all(np.diff(on) == 1), "one contact interval"
    assert abs(int(on[0]) - int(true_on[0])) <= 2
    assert abs(int(on[-1]) - int(true_on[-1])) <= 2
    np.testing.assert_array_equal(res.prior.hand.gripper, res.prior.hand.contact.astype(float))


def test_occluded_cup_frames_are_flagged_and_interpolated(scene):
    _, truth, res = scene
    # the hand slides over the cup for 4 frames; on the way there and back less than the color detector's
    # min_area_px (30) of it shows: those frames are occluded too
    assert np.flatnonzero(truth["hidden"]).tolist() == [24, 25, 26, 27]
    hidden = np.flatnonzero(np.array(truth["cup_px"]) < 30)
    assert set(np.flatnonzero(truth["hidden"])) <= set(hidden)
    np.testing.assert_array_equal(np.flatnonzero(res.object_occluded), hidden)
    top = truth["cup"] + np.array([0, 0, CUP_H_M])
    err = np.linalg.norm(res.prior.obj.positions_m - top, axis=1)
    assert np.all(np.isfinite(res.prior.obj.positions_m))
    assert np.all(np.isnan(res.object_boxes_px[hidden]))
    # linear interpolation across 4 frames of a smooth carry: within 3 cm; seen frames: within 1.5 cm
    assert err[hidden].max() < 0.03
    assert np.median(err[~res.object_occluded]) < 0.015
    px_err = np.linalg.norm(res.prior.obj.pixels - truth["camera"].project(top), axis=1)
    assert np.median(px_err) < 2.0


def test_the_waypoints_are_compressed_and_keep_grasp_and_release(scene):
    _, truth, res = scene
    wp = res.waypoints
    assert 3 <= len(wp) < len(res.prior) // 2
    np.testing.assert_array_equal(wp.hand.positions_m, res.prior.hand.positions_m[res.kept])
    on = np.flatnonzero(res.prior.hand.contact)
    assert on[0] in res.kept and on[-1] in res.kept
    err = np.linalg.norm(wp.hand.positions_m - truth["wrist"][res.kept], axis=1)
    assert err.max() < 0.02


def test_the_summary_is_json_ready(scene):
    import json

    _, _, res = scene
    data = json.loads(json.dumps(res.summary(), allow_nan=False))
    assert data["tag"] == "cup"
    assert {"t_s", "position_m", "contact"} <= set(data["waypoints"][0])
    assert len(data["object_track"]["pixels"]) == len(res)


def test_same_recording_same_prior(scene):
    path, _, res = scene
    again = extract_prior(path, config=SURFACE)
    np.testing.assert_array_equal(again.prior.hand.positions_m, res.prior.hand.positions_m)
    np.testing.assert_array_equal(again.kept, res.kept)
    assert again.tag_counts == res.tag_counts


# errors ---------------------------------------------------------------------------------------------------------------
def test_no_hand_is_an_error_naming_the_recording(tmp_path):
    path = tmp_path / "no-hand"
    write_scene(path, glove=False)
    with pytest.raises(RecordingError, match="no hand") as info:
        extract_prior(path)
    assert info.value.path == path and str(path) in str(info.value)


def test_no_contact_is_an_error(tmp_path):
    path = tmp_path / "no-contact"
    write_scene(path, grasp=False)
    with pytest.raises(RecordingError, match="no contact") as info:
        extract_prior(path)
    assert info.value.path == path


class WholeFrameOnly(ObjectDetector):
    """Finds a cup in whole frames only: the anchor crops see nothing."""

    def detect(self, rgb: np.ndarray) -> list[ObjectDetection]:
        from viewil_vision import ColorObjectDetector

        if rgb.shape[:2] != (H, W):
            return []
        return ColorObjectDetector().detect(rgb)


def test_no_object_in_the_anchor_boxes_is_an_error(scene):
    path, _, _ = scene
    with pytest.raises(RecordingError, match="anchor boxes") as info:
        extract_prior(path, object_detector=WholeFrameOnly())
    assert info.value.path == path


def test_bad_config_and_plugin_names_fail_before_reading(scene):
    path, _, _ = scene
    with pytest.raises(ConfigError, match="near_off_m"):
        PriorExtractionConfig.parse("prior", {"near_on_m": 0.1, "near_off_m": 0.05})
    with pytest.raises(LookupError, match="did you mean 'marker'"):
        extract_prior(path, hand_detector="markr")
    with pytest.raises(RecordingError, match="not a folder"):
        extract_prior(path / "missing")


# the pieces -----------------------------------------------------------------------------------------------------------
def test_anchor_boxes_are_centred_scaled_and_clipped():
    boxes = anchor_boxes(np.array([40.0, 30.0, 60.0, 50.0]), scales=(1.0, 2.0), aspects=(1.0,), width_px=W, height_px=H)
    np.testing.assert_array_equal(boxes, [[40, 30, 60, 50], [30, 20, 70, 60]])
    wide = anchor_boxes(np.array([40.0, 30.0, 60.0, 50.0]), scales=(1.0,), aspects=(4.0,), width_px=W, height_px=H)
    np.testing.assert_array_equal(wide, [[30, 35, 70, 45]])
    edge = anchor_boxes(np.array([0.0, 0.0, 10.0, 10.0]), scales=(3.0,), aspects=(1.0,), width_px=W, height_px=H)
    np.testing.assert_array_equal(edge, [[0, 0, 20, 20]])
    with pytest.raises(ShapeError):
        anchor_boxes(np.array([np.nan, 0, 1, 1]), scales=(1.0,), aspects=(1.0,), width_px=W, height_px=H)


def test_interpolate_missing_is_linear_in_time_and_holds_the_ends():
    t = np.array([0.0, 1.0, 2.0, 4.0, 5.0])
    v = np.array([[np.nan], [1.0], [np.nan], [5.0], [np.nan]])
    out = interpolate_missing(t, v, np.isnan(v[:, 0]))
    np.testing.assert_allclose(out[:, 0], [1.0, 1.0, 2.333333333, 5.0, 5.0])
    with pytest.raises(ShapeError):
        interpolate_missing(t, v, np.ones(5, dtype=bool))


def test_the_contact_rule_needs_motion_and_duration():
    cfg = PriorExtractionConfig()
    n = 40
    t = np.arange(n) / FPS
    gap = np.full(n, 0.2)
    gap[10:30] = 0.04
    obj = np.zeros((n, 3))
    wrist = obj + [0.0, 0.0, 0.04]
    # near but still: a hand beside a distractor
    assert contact_from_gaps(t, gap, obj, wrist, cfg) == []
    # the object moves 10 cm between frames 15 and 25 with the hand on it
    moving = obj.copy()
    moving[15:25, 0] = np.linspace(0.0, 0.1, 10)
    moving[25:, 0] = 0.1
    wrist = moving + [0.0, 0.0, 0.04]
    wrist[10:15, 1] = np.linspace(0.05, 0.0, 5) + 0.0  # approaching until frame 14
    wrist[30:, 1] = 0.05
    found = contact_from_gaps(t, gap, moving, wrist, cfg)
    assert len(found) == 1 and abs(found[0][0] - 13) <= 1 and found[0][1] == 29
    # an unseen gap (the hand hides the object) keeps the state; a too-short contact is dropped
    hidden = gap.copy()
    hidden[18:22] = np.nan
    assert contact_from_gaps(t, hidden, moving, wrist, cfg) == found
    short = PriorExtractionConfig(min_contact_s=5.0)
    assert contact_from_gaps(t, gap, moving, wrist, short) == []


def test_centre_behind_surface_moves_the_object_half_its_visible_width_along_the_ray(scene):
    path, _, res = scene
    centre = extract_prior(path)  # default object_depth_rule: centre_behind_surface
    cam = res.camera
    seen = ~res.object_occluded & ~res.object_no_depth
    surf, deep = res.prior.obj.positions_m[seen], centre.prior.obj.positions_m[seen]
    origin = cam.world_from_camera[:3, 3]
    # the same viewing ray, further away by half the box's smaller visible extent (the cup's diameter: ~CUP_R_M)
    ray = (surf - origin) / np.linalg.norm(surf - origin, axis=1, keepdims=True)
    shift = deep - surf
    np.testing.assert_allclose(np.cross(shift, ray), 0.0, atol=1e-9)
    along = np.einsum("ij,ij->i", shift, ray)
    assert np.all(along > 0)
    assert abs(float(np.median(along)) - CUP_R_M) < 0.01
    assert centre.tag == res.tag


def test_visible_width_and_behind_surface_helpers():
    cam = Camera(
        width_px=100, height_px=80, fx_px=200.0, fy_px=100.0, cx_px=50.0, cy_px=40.0, world_from_camera=np.eye(4)
    )
    # 40 px wide at fx 200 and 1 m: 0.2 m; 30 px high at fy 100: 0.3 m; the smaller is the width
    assert visible_width_m(cam, np.array([10.0, 10.0, 50.0, 40.0]), 1.0) == pytest.approx(0.2)
    p = behind_surface(cam, np.array([0.0, 0.0, 1.0]), 0.05)
    np.testing.assert_allclose(p, [0.0, 0.0, 1.05])
    np.testing.assert_allclose(behind_surface(cam, np.array([0.3, 0.0, 0.4]), 0.5), [0.6, 0.0, 0.8])
    np.testing.assert_allclose(behind_surface(cam, np.array([0.3, 0.0, 0.4]), float("nan")), [0.3, 0.0, 0.4])


def test_back_surface_depth_reads_the_slanted_plane_behind_a_nearer_object():
    # a palm: a plane whose depth grows 1 mm per row and 0.5 mm per column, 0.80 m at pixel (30.5, 20.5)
    vv, uu = np.mgrid[0:41, 0:61] + 0.5
    depth = 0.80 + 0.001 * (vv - 20.5) + 0.0005 * (uu - 30.5)
    held = depth.copy()
    held[8:41, 26:50] = 0.75  # an object held 5 cm in front hides the pixel and most of the window
    held[0:3, :] = np.nan  # holes are skipped, never read as 0 m
    kw = {"radius_px": 10, "quantile": 0.97, "tol_m": 0.02}
    for d in (depth, held):
        assert back_surface_depth(d, np.array([30.5, 20.5]), **kw) == pytest.approx(0.80, abs=1e-9)
    # the median of the surface read at the pixel would be the object's: the back one is the plane's
    assert float(np.median(held[15:26, 25:36])) == pytest.approx(0.75)
    # fewer than 6 back pixels: their median; nothing valid: NaN
    few = np.full((5, 5), np.nan)
    few[0, :3] = 0.9
    assert back_surface_depth(few, np.array([2.5, 2.5]), **kw) == pytest.approx(0.9)
    assert np.isnan(back_surface_depth(np.full((5, 5), np.nan), np.array([2.5, 2.5]), **kw))


def test_contact_onset_and_release_follow_the_objects_pixel_motion():
    cfg = PriorExtractionConfig()
    n = 60
    t = np.arange(n) / FPS
    gap = np.full(n, 0.2)
    gap[10:50] = 0.03  # the hand is near from frame 10 to 49: it closes, carries (20-35), opens, leaves
    pos = np.zeros((n, 3))
    pos[20:36, 0] = np.linspace(0.0, 0.15, 16)
    pos[36:, 0] = 0.15
    wrist = pos + [0.0, 0.0, 0.04]
    wrist[45:, 2] += np.linspace(0.0, 0.1, 15)  # the hand rises away after opening (frames 36-44)
    pixels = np.full((n, 2), 50.0)
    pixels[:, 0] += pos[:, 0] * 400  # 4 px per cm in the image
    # the grip rule alone holds through the closing and the opening (the hand and object both still)
    assert contact_from_gaps(t, gap, pos, wrist, cfg) == [(10, 46)]
    # with the pixel track: from the last frame it stood still (20: the grasp is complete by then) to the last
    # before it stood still again (35 is at rest)
    assert contact_from_gaps(t, gap, pos, wrist, cfg, pixels_px=pixels) == [(20, 34)]
    # a hand still holding the object when the video ends keeps it to the end
    held = wrist.copy()
    held[45:, 2] = held[44, 2]
    near = gap.copy()
    near[50:] = 0.03
    assert contact_from_gaps(t, near, pos, held, cfg, pixels_px=pixels) == [(20, n - 1)]
