"""Simulated human demonstrations (viewil_sim.human): the recording, scene.json, truth.json, detectors, determinism."""

import json
import warnings

import numpy as np
import pytest
from viewil_sim import PandaWorld
from viewil_sim import renderer as renderer_module
from viewil_sim.camera import CameraRig
from viewil_sim.clutter import PATH_CLEARANCE_M, path_distance
from viewil_sim.hand import SLEEVE_RGBA
from viewil_sim.human import HUMAN_TASKS, SHADOW_MAP_PX, HumanWorld, Timeline, plan_demo, scene_from_json
from viewil_sim.renderer import EglUnavailableWarning, FrameGrabber, label_image

from view_core.demo_record import HumanDemo, HumanDemoRecorder
from view_core.errors import ConfigError, RecordingError, ShapeError
from view_core.recording import open_recording
from view_core.registry import Registry

W, H = 160, 120


def record(world, out, task="pick", *, clutter=2, seed=3, width=W, height=H, renderer="auto", labels=True):
    # where EGL does not load the fallback warns; that is tested below, and not a failure of these tests
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EglUnavailableWarning)
        demo = HumanDemo(
            task=task,
            clutter=clutter,
            seed=seed,
            fps=20,
            width_px=width,
            height_px=height,
            renderer=renderer,
            labels=labels,
        )
        return world.record_human(demo, out)


@pytest.fixture(scope="module")
def world():
    return PandaWorld()


@pytest.fixture(scope="module")
def pick(world, tmp_path_factory):
    out = record(world, tmp_path_factory.mktemp("human") / "pick")
    truth = json.loads((out / "truth.json").read_text())
    scene = json.loads((out / "scene.json").read_text())
    return out, truth, scene


def test_panda_world_records_human_demos_and_needs_no_connection(world):
    assert isinstance(world, HumanDemoRecorder)
    assert Registry().load("robots", "pybullet-panda") is PandaWorld


def test_the_recording_round_trips_with_the_camera_and_the_truth_times(pick, world):
    out, truth, _ = pick
    rec = open_recording(out)
    n = len(truth["times_s"])
    assert len(rec) == n >= 50  # a few seconds at 20 Hz
    np.testing.assert_allclose(rec.times_s, np.arange(n) / 20.0)
    cam = rec.camera
    assert (cam.width_px, cam.height_px) == (W, H)
    np.testing.assert_allclose(cam.world_from_camera, world.camera.world_from_camera, atol=1e-12)
    assert cam.fx_px == pytest.approx(world.camera.fx_px * H / world.camera.height_px)
    assert rec.provenance["task"] == "pick" and rec.provenance["renderer"] in ("egl", "tiny")
    # how the shadows were drawn: the EGL renderer's shadow map (None with the tiny renderer)
    assert rec.provenance["shadow_map_px"] == (SHADOW_MAP_PX if rec.provenance["renderer"] == "egl" else None)
    frame = rec.frame(0)
    assert frame.rgb.shape == (H, W, 3) and frame.depth_m.shape == (H, W)
    # depth is metres along the optical axis: at the cup's projected centre it reads the cup's front surface
    cup = np.array(truth["objects"][0]["positions_m"][0])
    u, v = cam.project(cup[None])[0]
    measured = float(frame.depth_m[int(v), int(u)])
    expected = float(cam.depth(cup[None])[0])
    assert expected - 0.04 < measured < expected  # 2.5 cm radius in front of the centre, 1 mm depth units


def test_truth_and_scene_have_their_keys_and_shapes(pick):
    _, truth, scene = pick
    n = len(truth["times_s"])
    assert truth["tag"] == "cup" and truth["tags"] == ["cup"] and truth["task"] == "pick"
    assert np.asarray(truth["wrist_m"]).shape == (n, 3)
    contact = np.asarray(truth["contact"])
    assert contact.shape == (n,) and contact.dtype == bool and contact.any() and not contact[0]
    names = [o["name"] for o in truth["objects"]]
    assert names[0] == "cup" and len(names) == 3  # the cup and two distractors
    for o in truth["objects"]:
        assert np.asarray(o["positions_m"]).shape == (n, 3)
    assert scene["targets"] == ["cup"]
    assert [o["name"] for o in scene["objects"]] == names
    assert {"name", "label", "shape", "size_m", "position_m", "yaw_rad", "rgba"} <= set(scene["objects"][0])
    assert scene["objects"][1]["label"] == "orange"  # the colour nearest the cup's comes first
    start = scene_from_json(pick[0])
    np.testing.assert_allclose(start.object_position_m, truth["objects"][0]["positions_m"][0], atol=2e-3)


def test_the_cup_moves_with_the_wrist_while_in_contact(pick):
    _, truth, _ = pick
    contact = np.asarray(truth["contact"])
    wrist = np.asarray(truth["wrist_m"])
    cup = np.asarray(truth["objects"][0]["positions_m"])
    rel = cup[contact] - wrist[contact]
    assert np.max(np.linalg.norm(rel - rel[0], axis=1)) < 0.005  # the constraint is stiff: within 5 mm
    assert cup[-1, 2] - cup[0, 2] > 0.12  # lifted (15 cm script)
    before = ~contact & (np.arange(len(contact)) < np.argmax(contact))
    assert np.ptp(cup[before], axis=0).max() < 1e-3  # untouched before the grasp
    for o in truth["objects"][1:]:  # the distractors stay where they were put
        p = np.asarray(o["positions_m"])
        assert np.ptp(p, axis=0).max() < 1e-3


def test_the_glove_and_the_cup_are_found_by_the_marker_and_color_detectors(pick):
    out, truth, _ = pick
    reg = Registry()
    hand_detector = reg.create("hand_detectors", "marker", min_area_px=20)
    object_detector = reg.create("object_detectors", "color")
    rec = open_recording(out)
    cam = rec.camera
    wrist_px = cam.project(np.asarray(truth["wrist_m"]))
    cup_px = cam.project(np.asarray(truth["objects"][0]["positions_m"]))
    both = 0
    for i in range(0, len(rec), 4):
        rgb = rec.color(i)
        hand = hand_detector.detect(rgb)
        cups = [d for d in object_detector.detect(rgb) if d.tag == "cup"]
        if hand is None or not cups:
            continue
        x0, y0, x1, y1 = hand.box_px
        u, v = wrist_px[i]
        assert x0 - 2 <= u <= x1 + 2 and y0 - 2 <= v <= y1 + 2  # the true wrist projects into the glove's box
        assert np.linalg.norm(cups[0].centroid_px - cup_px[i]) < 6.0  # near the cup's centre (partly hidden)
        both += 1
    assert both >= 5


def test_the_recording_carries_the_simulators_segmentation_with_one_id_per_object(pick):
    out, _, scene = pick
    rec = open_recording(out)
    objects = [o["label"] for o in scene["objects"]]
    assert dict(rec.segmentation_labels) == {1: "hand", 2: "hand_palm", **{3 + k: x for k, x in enumerate(objects)}}
    seen = set()
    for i in range(0, len(rec), 5):
        seen |= set(np.unique(rec.segmentation(i)).tolist())
    assert seen == set(range(len(rec.segmentation_labels) + 1))  # nothing, the hand, its palm and every object


def test_without_labels_the_recording_is_what_a_camera_gives_with_the_same_colour_and_depth(world, pick, tmp_path):
    out, _, _ = pick
    plain = record(world, tmp_path / "plain", labels=False)
    rec = open_recording(plain)
    assert not rec.has_segmentation and dict(rec.segmentation_labels) == {}
    assert not (plain / "segmentation").exists()
    assert "segmentation_labels" not in json.loads((plain / "recording.json").read_text())
    # the segmentation is a pass of its own: the colour and depth files are the labelled recording's, byte for byte
    labelled = open_recording(out)
    assert len(rec) == len(labelled)
    for name in ("color", "depth"):
        for f in sorted((out / name).iterdir()):
            assert (plain / name / f.name).read_bytes() == f.read_bytes(), f"{name}/{f.name}"
    for name in ("truth.json", "scene.json"):
        assert (plain / name).read_bytes() == (out / name).read_bytes()
    with pytest.raises(ConfigError, match=r"no segmentation: .*viewil demo record --labels"):
        Registry().create("hand_detectors", "sim-truth").detect_frame(rec.frame(0))


def test_sim_truth_finds_the_true_wrist_and_cup_in_the_recording(pick):
    out, truth, _ = pick
    reg = Registry()
    hands, objects = reg.create("hand_detectors", "sim-truth"), reg.create("object_detectors", "sim-truth")
    rec = open_recording(out)
    wrist_px = rec.camera.project(np.asarray(truth["wrist_m"]))
    cup_px = rec.camera.project(np.asarray(truth["objects"][0]["positions_m"]))
    wrist_err, cup_err = [], []
    for frame in rec:
        hand = hands.detect_frame(frame)
        assert hand is not None  # the hand is in view throughout
        wrist_err.append(np.linalg.norm(hand.wrist_px - wrist_px[frame.index]))
        cup = next(d for d in objects.detect_frame(frame) if d.tag == "cup")
        cup_err.append(np.linalg.norm(cup.centroid_px - cup_px[frame.index]))
    # at 160 x 120 a pixel is ~3.5 mm on the table. Measured (2026-12-18): wrist median 0.22 px, max 0.73, cup
    # median 0.29 px with EGL; the tiny renderer's pixels sit ~1 px off the camera model's (wrist median 1.11, max
    # 1.32, cup 0.81): the bounds hold for both renderers
    assert np.median(wrist_err) < 1.5 and np.max(wrist_err) < 2.0
    assert np.median(cup_err) < 1.5


def test_the_sleeve_is_not_labelled_the_palm_and_fingers_are(world):
    cfg = world.config
    rig = CameraRig(
        width_px=160, height_px=120, fov_deg=cfg.camera_fov_deg, eye_m=cfg.camera_eye_m, target_m=cfg.camera_target_m
    )
    demo = plan_demo("pick", cfg, clutter=0, workspace=world.workspace, camera=rig.camera, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EglUnavailableWarning)
        scene = HumanWorld(cfg, rig, demo, "auto")
    try:
        wrist, _ = demo.timeline.at(0.0)
        scene.hand.pose(wrist, 0.0)
        _, _, raw = scene.grabber.grab(links=True)
        ids = label_image(raw, scene.segmentation_table)
        body, link = raw & 0xFFFFFF, (raw >> 24) - 1
        on_hand = (raw >= 0) & (body == scene.hand.body)
        c = scene.client
        sleeve = [s[1] for s in c.getVisualShapeData(scene.hand.body) if np.allclose(s[7], SLEEVE_RGBA)]
        is_sleeve = on_hand & np.isin(link, sleeve)
        assert is_sleeve.any() and not ids[is_sleeve].any()
        assert set(np.unique(ids[on_hand & ~is_sleeve]).tolist()) == {1, 2}
        assert (ids[(raw >= 0) & (body == scene.bodies["cup"])] == 3).all()
    finally:
        scene.close()


def test_the_robot_is_not_in_the_scene_nor_in_any_pixel(world):
    cfg = world.config
    rig = CameraRig(width_px=64, height_px=48, fov_deg=50.0, eye_m=cfg.camera_eye_m, target_m=cfg.camera_target_m)
    demo = plan_demo("move", cfg, clutter=3, workspace=world.workspace, camera=rig.camera, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EglUnavailableWarning)
        scene = HumanWorld(cfg, rig, demo, "auto")
    try:
        c = scene.client
        bodies = [c.getBodyUniqueId(i) for i in range(c.getNumBodies())]
        names = {c.getBodyInfo(b)[1].decode() for b in bodies}
        assert not any("panda" in n for n in names)
        scene.hand.pose(np.array([0.45, 0.0, 0.15]), 0.5)
        _, _, seg = scene.grabber.grab(segmentation=True)
        assert seg is not None
        seen = set(np.unique(seg).tolist())
        assert scene.hand.body in seen and scene.bodies["cup"] in seen
        assert seen <= {-1, *bodies}
    finally:
        scene.close()


def test_the_same_seed_gives_the_same_truth_and_another_seed_another(world, tmp_path):
    # tiny frames from the tiny renderer (EGL costs ~30 ms a frame whatever the size): the truth is the physics'
    a = record(world, tmp_path / "a", "push", seed=11, width=32, height=24, renderer="tiny")
    b = record(world, tmp_path / "b", "push", seed=11, width=32, height=24, renderer="tiny")
    c = record(world, tmp_path / "c", "push", seed=12, width=32, height=24, renderer="tiny")
    ta, tb, tc = ((p / "truth.json").read_text() for p in (a, b, c))
    assert ta == tb and ta != tc
    assert (a / "scene.json").read_text() == (b / "scene.json").read_text()
    truth = json.loads(ta)
    cup = np.asarray(truth["objects"][0]["positions_m"])
    assert 0.08 < np.linalg.norm(cup[-1, :2] - cup[0, :2]) < 0.22  # pushed 10-20 cm over the table
    assert cup[:, 2].max() < cup[0, 2] + 0.02  # ... along it, not lifted


def test_a_sequence_moves_two_objects_one_after_the_other(world, tmp_path):
    out = record(world, tmp_path / "seq", "sequence", clutter=2, seed=4, width=32, height=24, renderer="tiny")
    truth = json.loads((out / "truth.json").read_text())
    assert truth["tags"] == ["cup", "blue"] and truth["tag"] == "cup"
    (a, b) = truth["subtasks"]
    assert a["grasp_frame"] < a["release_frame"] < b["grasp_frame"] < b["release_frame"]
    pos = {o["name"]: np.asarray(o["positions_m"]) for o in truth["objects"]}
    assert {o["label"] for o in truth["objects"][2:]} <= {"orange", "yellow", "purple"}  # blue is taken by B
    for name, goal in zip(("cup", "blue"), truth["goals_m"], strict=True):
        track = pos[name]
        assert np.linalg.norm(track[0, :2] - track[-1, :2]) > 0.12  # moved 15-30 cm
        np.testing.assert_allclose(track[-1, :2], goal[:2], atol=0.02)  # set down at its goal
    cup_still_while_b_moves = pos["cup"][b["grasp_frame"] :]
    assert np.ptp(cup_still_while_b_moves, axis=0).max() < 2e-3


def test_distractors_keep_clear_of_the_cups_path(world):
    cam = world.camera
    for seed in range(5):
        demo = plan_demo("push", world.config, clutter=5, workspace=world.workspace, camera=cam, seed=seed)
        cup, *others = demo.objects
        path = np.array([cup.position_m[:2], demo.goals_m[0][:2]])
        for o in others:
            d = path_distance(np.array(o.position_m[:2]), path)[0]
            assert d >= o.radius_m + cup.radius_m + PATH_CLEARANCE_M - 1e-9
        assert others[0].label == "orange"


def test_timeline_is_minimum_jerk_between_its_corners():
    tl = Timeline()
    tl.start(np.zeros(3))
    tl.move(np.array([0.25, 0.0, 0.0]), 0.25)  # 1 s
    tl.hold(0.5, curl=1.0)
    w, curl = tl.at(0.5)
    np.testing.assert_allclose(w, [0.125, 0.0, 0.0])  # halfway by symmetry
    np.testing.assert_allclose(tl.at(1.0)[0], [0.25, 0.0, 0.0])
    assert tl.at(1.25)[1] == pytest.approx(0.5) and tl.at(9.0)[1] == 1.0
    assert curl == 0.0 and tl.end_s == pytest.approx(1.5)


def test_bad_arguments_are_refused_before_anything_is_written(world, tmp_path):
    with pytest.raises(ShapeError, match="task must be one of"):
        record(world, tmp_path / "x", "wave")
    with pytest.raises(ConfigError, match="fps"):
        world.record_human(HumanDemo(task="pick", fps=25, width_px=W, height_px=H), tmp_path / "y")
    with pytest.raises(ShapeError, match="clutter"):
        record(world, tmp_path / "z", clutter=99)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "f").write_text("x")
    with pytest.raises(RecordingError, match="not an empty folder"):
        record(world, tmp_path / "full")
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
    assert set(HUMAN_TASKS) == {"pick", "push", "move", "sequence"}


def test_without_egl_the_tiny_renderer_is_used_with_a_warning(world, monkeypatch):
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    client = BulletClient(connection_mode=pybullet.DIRECT)
    rig = CameraRig(width_px=32, height_px=24, fov_deg=50.0, eye_m=(1.0, 0.0, 1.0), target_m=(0.0, 0.0, 0.0))
    try:
        monkeypatch.setattr(renderer_module.importlib.util, "find_spec", lambda name: None)
        with pytest.warns(EglUnavailableWarning, match="tiny renderer"):
            grabber = FrameGrabber(client=client, rig=rig, choice="auto")
        assert grabber.kind == "tiny"
        rgb, depth, seg = grabber.grab()
        assert rgb.shape == (24, 32, 3) and depth.shape == (24, 32) and seg is None
        with pytest.raises(ConfigError, match="renderer egl"):
            FrameGrabber(client=client, rig=rig, choice="egl")
    finally:
        client.disconnect()
