"""Drawing a human demonstration's frames in helper processes (viewil_sim.human_render): the same bytes as drawing
them in the simulating process, errors that name the frame, nothing half-written left behind, helpers that close.
"""

import filecmp
import json
import re
import threading
import time
import warnings

import numpy as np
import pytest
from viewil_sim import PandaWorld, human
from viewil_sim.human import HumanWorld, make_rig, plan_demo, record_human
from viewil_sim.human_render import (
    CHUNK_FRAMES,
    Chunk,
    FrameFailed,
    FrameWriter,
    RenderPool,
    auto_workers,
    make_chunks,
    merge_parts,
    world_key,
    write_chunk,
)
from viewil_sim.poses import PoseLayout
from viewil_sim.renderer import EglUnavailableWarning

from view_core.demo_record import HumanDemo
from view_core.errors import ConfigError, RecordingError, ShapeError
from view_core.recording import RecordingWriter, open_recording

# small frames keep the test short; EGL's cost per frame hardly depends on the size (~25 ms even at 64 x 48)
W, H = 96, 72


@pytest.fixture(scope="module")
def world():
    return PandaWorld()


def record(world, out, *, task="pick", clutter=2, seed=3, labels=False, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EglUnavailableWarning)  # where EGL does not load: the tiny renderer
        demo = HumanDemo(
            task=task, clutter=clutter, seed=seed, fps=20, width_px=W, height_px=H, renderer="auto", labels=labels
        )
        return record_human(world.config, demo, out_dir=out, workspace=world.workspace, **kw)


def files(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


def assert_same_files(a, b):
    names = files(a)
    assert names == files(b)
    different = [n for n in names if not filecmp.cmp(a / n, b / n, shallow=False)]
    assert different == []


@pytest.fixture(scope="module")
def serial(world, tmp_path_factory):
    return record(world, tmp_path_factory.mktemp("serial") / "rec", workers=1)


def test_frames_drawn_by_other_interpreters_are_the_same_bytes(world, serial, tmp_path):
    # every frame from two helper processes (each rebuilds the world from the request), in chunks of 5 they take
    # in turn: every PNG, recording.json, truth.json and scene.json equal the serial recording's, byte for byte
    helpers = record(world, tmp_path / "helpers", workers=2, draw_in_main=False, chunk_frames=5)
    assert_same_files(serial, helpers)
    rec = open_recording(helpers)
    assert len(rec) == len(json.loads((serial / "truth.json").read_text())["times_s"]) >= 50
    assert not (helpers / ".render-parts").exists()


def test_the_simulating_process_and_a_helper_sharing_the_frames_give_the_same_bytes(world, serial, tmp_path):
    shared = record(world, tmp_path / "shared", workers=2, chunk_frames=4)
    assert_same_files(serial, shared)


def test_with_labels_a_helpers_segmentation_is_the_same_bytes_too(world, tmp_path):
    alone = record(world, tmp_path / "alone", workers=1, labels=True)
    shared = record(world, tmp_path / "shared", workers=2, chunk_frames=4, labels=True)
    assert open_recording(shared).has_segmentation
    assert_same_files(alone, shared)


def test_a_frame_that_fails_in_a_helper_names_its_frame_and_leaves_no_recording(world, tmp_path, monkeypatch):
    def cut(times_s, poses, size, processes):
        chunks = make_chunks(times_s, poses, size)
        c = chunks[1]  # frames 4-7: a pose vector one number short, which the helper cannot apply
        chunks[1] = Chunk(index=c.index, start=c.start, times_s=c.times_s, poses=c.poses[:, :-1])
        return chunks

    monkeypatch.setattr(human, "make_chunks", cut)
    with pytest.raises(RecordingError, match=r"\(frame 4\): render worker 1 failed: drawing failed: ShapeError") as e:
        record(world, tmp_path / "helper", workers=1, draw_in_main=False, chunk_frames=4)
    assert e.value.frame == 4 and "pose vector" in str(e.value)
    assert not (tmp_path / "helper").exists()


def test_a_non_finite_pose_from_the_physics_names_its_frame_and_leaves_the_folder_as_it_was(
    world, tmp_path, monkeypatch
):
    simulate = HumanWorld.simulate

    def broken(self, per, fps):
        truth, poses = simulate(self, per, fps)
        poses[7, 0] = np.nan  # frame 7's first body position
        return truth, poses

    monkeypatch.setattr(HumanWorld, "simulate", broken)
    (tmp_path / "here").mkdir()  # existed (empty) before: it is left empty
    with pytest.raises(RecordingError, match=r"\(frame 7\): the simulation gave a non-finite pose"):
        record(world, tmp_path / "here", workers=1)
    assert list((tmp_path / "here").iterdir()) == []


def test_a_frame_that_cannot_be_written_is_named(world, tmp_path):
    cam = make_rig(world.config, 8, 6).camera
    writer = RecordingWriter(path=tmp_path / "r", camera=cam, segmentation_labels={1: "hand"})
    frames = FrameWriter(writer, np.zeros((1, 1), np.uint16))
    frames.put(40, 0.0, np.zeros((6, 8, 3), np.uint8), np.ones((6, 8)), np.full((6, 8), -1, np.int32))
    frames.put(41, 0.05, np.zeros((6, 7, 3), np.uint8), np.ones((6, 8)), np.full((6, 8), -1, np.int32))
    with pytest.raises(FrameFailed, match=r"frame 41: writing failed: ShapeError: .*rgb expected \(6, 8, 3\)"):
        frames.close(ok=True)
    assert not (tmp_path / "r" / "recording.json").exists()


@pytest.fixture(scope="module")
def scene(world):
    cfg = world.config
    rig = make_rig(cfg, W, H)
    demo = plan_demo("pick", cfg, clutter=1, workspace=world.workspace, camera=rig.camera, seed=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EglUnavailableWarning)
        hw = HumanWorld(cfg, rig, demo, "auto")
    try:
        _, poses = hw.simulate(12, 20.0)
        hw.grabber.warm_up()  # the key is a warmed-up world's (its first frame makes the EGL shadow map)
        key = world_key(hw, fingerprint=demo.fingerprint(), config_json=cfg.model_dump_json())
        kind = hw.grabber.kind
    finally:
        hw.close()
    setup = {
        "config": cfg.model_dump_json(),
        "workspace": {"lower": world.workspace.lower.tolist(), "upper": world.workspace.upper.tolist()},
        "request": {
            "task": "pick",
            "clutter": 1,
            "seed": 5,
            "fps": 20.0,
            "width_px": W,
            "height_px": H,
            "renderer": kind,
            "labels": False,
        },
    }
    return setup, key, poses


def pool(setup, tmp_path, n=1):
    parts = tmp_path / "out" / ".render-parts"
    parts.mkdir(parents=True)
    return RenderPool(n, setup={**setup, "parts": str(parts)}, parts=parts, out=tmp_path / "out"), parts


def test_a_helper_closes_its_world_and_exits_cleanly(scene, tmp_path):
    setup, key, poses = scene
    chunks = make_chunks(np.arange(12) / 20.0, poses[:12], 6)
    p, parts = pool(setup, tmp_path)
    with p:
        p.run(chunks, expected=key, provenance={"source": "test"})
        helper = p.helpers[0]
    assert helper.proc.returncode == 0 and helper.chunks_done == 2
    if key["renderer"] == "egl":  # the EGL plugin says so when it is unloaded
        assert "Destroy EGL" in (parts / "worker-1.log").read_text()
    merge_parts(parts, len(chunks), tmp_path / "out")
    assert len(open_recording(tmp_path / "out")) == 12


def test_a_helper_that_rebuilds_another_world_is_refused(scene, tmp_path):
    setup, key, poses = scene
    p, _ = pool(setup, tmp_path)
    with p, pytest.raises(RecordingError, match=r"rebuilt a different world \(plan differ\).*not deterministic"):
        p.run(make_chunks(np.arange(6) / 20.0, poses[:6]), expected={**key, "plan": "x"}, provenance={})


def test_a_helper_that_dies_is_an_error_naming_its_frames_not_a_hang(scene, tmp_path):
    setup, key, poses = scene
    chunks = make_chunks(np.arange(len(poses)) / 20.0, poses, 3)
    p, _ = pool(setup, tmp_path)
    errors = []

    def run():
        try:
            p.run(chunks, expected=key, provenance={})
        except RecordingError as exc:
            errors.append(exc)

    with p:
        thread = threading.Thread(target=run)
        thread.start()
        helper = p.helpers[0]
        deadline = time.monotonic() + 120
        while not helper.in_flight and time.monotonic() < deadline:  # it has chunks: it draws
            time.sleep(0.01)
        helper.proc.kill()
        thread.join(timeout=120)
    assert len(errors) == 1 and errors[0].frame is None
    assert re.search(r"render worker 1 exited \(code -9\) before it was done \(frames \d+-\d+", str(errors[0]))


def test_a_helper_that_cannot_build_its_world_says_why(scene, tmp_path):
    setup, key, poses = scene
    p, _ = pool({**setup, "request": {**setup["request"], "task": "wave"}}, tmp_path)
    with p, pytest.raises(RecordingError, match="render worker 1 failed while building its world: ShapeError: .*task"):
        p.run(make_chunks(np.arange(6) / 20.0, poses[:6]), expected=key, provenance={})


def test_chunks_whose_sidecars_disagree_are_not_merged(tmp_path, world):
    cam = make_rig(world.config, 8, 6).camera
    for k, source in enumerate(["a", "b"]):
        with RecordingWriter(path=tmp_path / "parts" / f"{k:05d}", camera=cam, provenance={"source": source}) as w:
            w.write(0.05 * k, np.zeros((6, 8, 3), np.uint8), np.ones((6, 8)))
    with pytest.raises(RecordingError, match="chunk 1's sidecar differs from chunk 0's"):
        merge_parts(tmp_path / "parts", 2, tmp_path)
    with pytest.raises(RecordingError, match="chunk 2 of the recording is missing"):
        merge_parts(tmp_path / "parts", 3, tmp_path)


def test_poses_drawn_in_another_client_are_where_they_were_captured(world):
    cfg = world.config
    rig = make_rig(cfg, 32, 24)
    demo = plan_demo("move", cfg, clutter=3, workspace=world.workspace, camera=rig.camera, seed=1)
    a, b = HumanWorld(cfg, rig, demo, "tiny"), HumanWorld(cfg, rig, demo, "tiny")
    try:
        _, poses = a.simulate(12, 20.0)
        assert poses.shape == (demo.n_frames(20.0), a.layout.size) and a.layout == b.layout
        assert a.layout.size == 7 * len(a.layout.bodies) + 10  # the hand's ten finger and thumb joints
        moved = poses[-1]  # after the cup was carried and set down
        assert not np.array_equal(moved, poses[0])
        a.layout.apply(a.client, moved)
        b.layout.apply(b.client, moved)
        # both clients hold the same numbers, bit for bit; the round trip itself is exact to rounding (pybullet
        # keeps orientations as matrices)
        assert np.array_equal(a.layout.capture(a.client), b.layout.capture(b.client))
        np.testing.assert_allclose(b.layout.capture(b.client), moved, rtol=0, atol=1e-12)
        with pytest.raises(ShapeError, match=rf"pose vector: expected \({a.layout.size},\) finite numbers"):
            b.layout.apply(b.client, moved[:-1])
    finally:
        a.close()
        b.close()
    assert PoseLayout(bodies=(0,), joints=((),)).size == 7


def test_the_frames_of_a_chunk_are_numbered_from_the_recordings(scene, tmp_path, world):
    # write_chunk in this process: a part is a recording of its own, its frames numbered from 0
    _, _, poses = scene
    cfg = world.config
    rig = make_rig(cfg, 32, 24)
    demo = plan_demo("pick", cfg, clutter=1, workspace=world.workspace, camera=rig.camera, seed=5)
    hw = HumanWorld(cfg, rig, demo, "tiny")
    try:
        (chunk,) = make_chunks(np.arange(10, 13) / 20.0, poses[10:13], 5)
        write_chunk(hw, chunk, parts=tmp_path, provenance={})
    finally:
        hw.close()
    part = open_recording(tmp_path / "00000")
    assert len(part) == 3 and part.times_s.tolist() == [0.5, 0.55, 0.6]


def test_after_the_warm_up_a_frame_depends_on_the_poses_alone(scene, world):
    # what lets any process draw any frame: world A draws frame 30 first, world B after frames 50 and 10; the EGL
    # plugin's first two frames (no shadows) are the warm-up's and are thrown away
    _, _, poses = scene
    cfg = world.config
    rig = make_rig(cfg, W, H)
    demo = plan_demo("pick", cfg, clutter=1, workspace=world.workspace, camera=rig.camera, seed=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EglUnavailableWarning)
        a, b = HumanWorld(cfg, rig, demo, "auto"), HumanWorld(cfg, rig, demo, "auto")
    try:
        drawn = []
        for hw, order in ((a, [30]), (b, [50, 10, 30])):
            hw.grabber.warm_up()
            assert hw.grabber._drawn == hw.grabber.warm_up_frames == (2 if hw.grabber.kind == "egl" else 0)
            for i in order:
                hw.layout.apply(hw.client, poses[i])
                frame = hw.grabber.grab(links=True)
            drawn.append(frame)
        for x, y in zip(*drawn, strict=True):
            assert np.array_equal(x, y)
    finally:
        a.close()
        b.close()


def test_chunks_shrink_towards_the_end_where_several_processes_draw_them():
    times, poses = np.arange(57) / 20.0, np.zeros((57, 3))
    sizes = [len(c.times_s) for c in make_chunks(times, poses, 6, processes=2)]
    assert sizes == [6] * 7 + [4, 3, 2, 2, 1, 1, 1, 1]  # each at most a quarter of the frames left
    assert [len(c.times_s) for c in make_chunks(times, poses, 6)] == [6] * 9 + [3]  # without processes: all full
    chunks = make_chunks(times, poses, 6, processes=3)
    assert [c.index for c in chunks] == list(range(len(chunks)))
    assert np.array_equal(np.concatenate([c.times_s for c in chunks]), times)  # every frame once, in order
    assert all(c.start == round(float(c.times_s[0]) * 20) for c in chunks)
    with pytest.raises(ValueError, match="processes must be >= 1"):
        make_chunks(times, poses, 6, processes=0)


def test_auto_workers_uses_the_cores_only_where_a_helper_pays():
    assert auto_workers(90, 640, 480, cores=2) == 2  # ~4.8 s of drawing: a helper's ~1 s start pays
    assert auto_workers(90, 640, 480, cores=1) == 1
    assert auto_workers(90, 640, 480, cores=16) == 4  # ~4.8 s of drawing: four helpers' starts pay
    assert auto_workers(57, 640, 480, cores=2) == 2  # a short recording at 640 x 480 (~3 s) too
    assert auto_workers(57, 160, 120, cores=2) == 1  # ~0.6 s of drawing: not worth a helper
    assert auto_workers(CHUNK_FRAMES, 4096, 4096, cores=8) == 1  # one chunk


def test_labels_must_be_a_bool(world, tmp_path):
    with pytest.raises(ConfigError, match="labels must be true or false, got 'yes'"):
        record(world, tmp_path / "r", labels="yes")
    assert not (tmp_path / "r").exists()


def test_workers_must_be_a_positive_integer(world, tmp_path):
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ConfigError, match="workers must be an integer >= 1"):
            record(world, tmp_path / "x", workers=bad)
    assert not (tmp_path / "x").exists()
