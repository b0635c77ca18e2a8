"""view_core.video_prior: scene.json and truth.json, the video-truth demonstration, the recording cache, and the
campaign checks and configuration fields of a video prior."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from view_core.campaign import parse_spec
from view_core.campaign.spec import check_plugins
from view_core.config import LearnConfig
from view_core.demo_record import HumanDemo, HumanDemoRecorder
from view_core.errors import ConfigError, RecordingError
from view_core.model import Camera
from view_core.recording import RecordingWriter
from view_core.registry import Registry
from view_core.video_prior import (
    RecordingCache,
    read_truth,
    recording_task,
    scene_from_json,
    video_demonstration,
)

N = 12
OFFSET = np.array([-0.04, -0.02, 0.005])


def camera(width: int = 64, height: int = 48) -> Camera:
    pose = np.eye(4)
    pose[:3, :3] = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # looking straight down
    pose[:3, 3] = [0.5, 0.0, 1.0]
    s = width / 64
    return Camera(
        width_px=width, height_px=height, fx_px=60 * s, fy_px=60 * s, cx_px=32 * s, cy_px=24 * s, world_from_camera=pose
    )


def scene_json(task: str = "pick") -> dict[str, Any]:
    return {
        "format": "viewil-scene",
        "version": 1,
        "task": task,
        "targets": ["cup"],
        "objects": [
            {
                "name": "box",
                "label": "orange",
                "role": "distractor",
                "shape": "box",
                "size_m": [0.05, 0.04, 0.04],
                "rgba": [0.95, 0.45, 0.05, 1.0],
                "position_m": [0.3, 0.1, 0.02],
                "yaw_rad": 0.5,
            },
            {"name": "cup", "label": "cup", "position_m": [0.5, -0.05, 0.05], "yaw_rad": 0.25},
        ],
    }


def truth_json() -> dict[str, Any]:
    t = np.arange(N) / 10.0
    grasp = np.array([0.5, -0.05, 0.07])
    robot = np.linspace(grasp + [0, 0, 0.2], grasp, 6).tolist() + np.linspace(grasp, grasp + [0, 0, 0.15], 6).tolist()
    wrist = np.asarray(robot) + OFFSET
    cup = np.tile([0.5, -0.05, 0.05], (N, 1))
    cup[6:, 2] += np.linspace(0, 0.15, 6)
    contact = [False] * 5 + [True] * 7
    return {
        "tag": "cup",
        "times_s": t.tolist(),
        "wrist_m": wrist.tolist(),
        "contact": contact,
        "objects": [{"name": "cup", "label": "cup", "positions_m": cup.tolist()}],
        "waypoints_m": [wrist[0].tolist(), wrist[5].tolist(), wrist[-1].tolist()],
        "hand_offset_m": OFFSET.tolist(),
    }


def write_folder(path: Path, *, task: str = "pick", truth: dict[str, Any] | None = None) -> Path:
    with RecordingWriter(path=path, camera=camera(), provenance={"source": "test_video_prior"}) as writer:
        for i in range(N):
            writer.write(i / 10.0, np.zeros((48, 64, 3), np.uint8), np.ones((48, 64), np.float32))
    (path / "scene.json").write_text(json.dumps(scene_json(task)))
    (path / "truth.json").write_text(json.dumps(truth or truth_json()))
    return path


# scene.json and truth.json ------------------------------------------------------------------------------------------
def test_the_scene_is_the_first_targets_start_pose(tmp_path):
    (tmp_path / "scene.json").write_text(json.dumps(scene_json()))
    scene = scene_from_json(tmp_path)
    np.testing.assert_allclose(scene.object_position_m, [0.5, -0.05, 0.05])
    assert scene.object_yaw_rad == 0.25
    assert recording_task(tmp_path) == "pick"
    (box,) = scene.others
    assert (box.name, box.shape, box.size_m, box.rgba, box.yaw_rad, box.role) == (
        "box",
        "box",
        (0.05, 0.04, 0.04),
        (0.95, 0.45, 0.05, 1.0),
        0.5,
        "distractor",
    )
    np.testing.assert_array_equal(box.position_m, [0.3, 0.1, 0.02])


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.pop("targets"), "targets"),
        (lambda d: d.update(targets=["mug"]), "no object named 'mug'"),
        (lambda d: d["objects"][1].update(position_m=[0.5, 0.1]), "objects['cup'].position_m: expected shape"),
        (lambda d: d["objects"][1].update(yaw_rad="north"), "objects['cup'].yaw_rad"),
        (lambda d: d["objects"][0].update(shape="cone"), "objects['box'].shape: expected one of box"),
        (lambda d: d["objects"][0].update(size_m=[0.05, 0.04]), "objects['box'].size_m: expected shape (3,)"),
        (lambda d: d["objects"][0].update(size_m=[0.05, 0.0, 0.04]), "objects['box'].size_m: expected positive"),
        (lambda d: d["objects"][0].pop("rgba"), "objects['box'].rgba: expected"),
        (lambda d: d["objects"][0].update(rgba=[2, 0, 0, 1]), "objects['box'].rgba: expected numbers in [0, 1]"),
        (lambda d: d["objects"][0].update(position_m=None), "objects['box'].position_m"),
        (lambda d: d["objects"][0].update(role="prop"), "objects['box'].role"),
        (lambda d: d["objects"][0].update(yaw_rad=float("nan")), "objects['box'].yaw_rad"),
        (lambda d: d["objects"].append("lamp"), "objects: expected objects with a string `name`"),
    ],
)
def test_a_bad_scene_names_the_file_and_the_field(tmp_path, edit, message):
    data = scene_json()
    edit(data)
    (tmp_path / "scene.json").write_text(json.dumps(data))
    with pytest.raises(RecordingError) as info:
        scene_from_json(tmp_path)
    assert message in str(info.value) and "scene.json" in str(info.value)


def test_a_missing_or_unreadable_scene_is_a_recording_error(tmp_path):
    with pytest.raises(RecordingError, match="no scene.json here"):
        scene_from_json(tmp_path)
    (tmp_path / "scene.json").write_text("{not json")
    with pytest.raises(RecordingError, match="not a readable scene.json"):
        scene_from_json(tmp_path)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(tag=3), "tag: expected a string"),
        (lambda d: d.update(tag="mug"), "no object labelled 'mug'"),
        (lambda d: d.update(contact=d["contact"][:-1]), f"contact: expected {N} booleans"),
        (lambda d: d["wrist_m"].pop(), f"wrist_m: expected shape ({N}, 3)"),
        (lambda d: d["objects"][0]["positions_m"][3].__setitem__(0, None), "positions_m: expected finite"),
    ],
)
def test_a_bad_truth_names_the_field(tmp_path, edit, message):
    data = truth_json()
    edit(data)
    (tmp_path / "truth.json").write_text(json.dumps(data))
    with pytest.raises(RecordingError) as info:
        read_truth(tmp_path)
    assert message in str(info.value) and "truth.json" in str(info.value)


# the video-truth demonstration -----------------------------------------------------------------------------------
def test_video_truth_is_the_true_wrist_moved_to_the_robots_grasp_point(tmp_path):
    folder = write_folder(tmp_path / "rec")
    demo = video_demonstration(folder, "video-truth", task="pick", robot_camera=camera(), extraction={})
    truth = truth_json()
    hand = demo.prior.hand
    np.testing.assert_allclose(hand.positions_m, np.asarray(truth["wrist_m"]) - OFFSET)
    np.testing.assert_array_equal(hand.contact, truth["contact"])
    np.testing.assert_array_equal(hand.gripper, np.asarray(truth["contact"], dtype=float))
    cup = np.asarray(truth["objects"][0]["positions_m"])
    np.testing.assert_allclose(demo.prior.obj.positions_m, cup)
    np.testing.assert_allclose(demo.prior.obj.pixels, camera().project(cup))
    np.testing.assert_allclose(demo.task.goal_m, cup[-1])
    assert demo.task.kind == "pick"
    np.testing.assert_allclose(demo.scene.object_position_m, [0.5, -0.05, 0.05])
    # the evaluation fields: the corners' frames and their robot equivalents
    np.testing.assert_array_equal(demo.keyframes, [0, 5, N - 1])
    np.testing.assert_allclose(demo.true_waypoints_m, np.asarray(truth["waypoints_m"]) - OFFSET)


def test_pixels_follow_the_robot_camera_at_another_resolution_or_are_dropped(tmp_path):
    folder = write_folder(tmp_path / "rec")
    big = video_demonstration(folder, "video-truth", task="pick", robot_camera=camera(128, 96), extraction={})
    cup = np.asarray(truth_json()["objects"][0]["positions_m"])
    np.testing.assert_allclose(big.prior.obj.pixels, camera(128, 96).project(cup), atol=1e-9)
    elsewhere = camera()
    moved = np.array(elsewhere.world_from_camera)
    moved[0, 3] += 0.1
    other = Camera(**{**elsewhere.__dict__, "world_from_camera": moved})
    assert (
        video_demonstration(folder, "video-truth", task="pick", robot_camera=other, extraction={}).prior.obj.pixels
        is None
    )


def test_a_recording_of_another_task_is_refused_naming_both(tmp_path):
    folder = write_folder(tmp_path / "rec", task="push")
    with pytest.raises(ConfigError) as info:
        video_demonstration(folder, "video-truth", task="pick", robot_camera=None, extraction={})
    assert info.value.key == "task" and "'push'" in str(info.value) and "'pick'" in str(info.value)


# the recording cache --------------------------------------------------------------------------------------------
class Recorder(HumanDemoRecorder):
    def __init__(self) -> None:
        self.calls: list[HumanDemo] = []

    def record_human(self, demo: HumanDemo, out_dir: str | Path) -> Path:
        self.calls.append(demo)
        return write_folder(Path(out_dir), task=demo.task)


def test_the_cache_records_each_request_once_and_leaves_no_partial_folder(tmp_path):
    cache = RecordingCache(tmp_path / "cache")
    robot = Recorder()
    a = cache.get(robot, "panda", HumanDemo(task="pick", seed=3))
    b = cache.get(robot, "panda", HumanDemo(task="pick", seed=3))
    c = cache.get(robot, "panda", HumanDemo(task="pick", seed=4))
    assert a == b != c and len(robot.calls) == 2 and cache.recorded == 2
    assert (a / "scene.json").is_file() and (a / "truth.json").is_file()
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == sorted([a.name, c.name])  # no temporary left
    # another robot configuration is another recording
    assert cache.get(robot, "panda-other", HumanDemo(task="pick", seed=3)) != a


def test_a_failed_recording_leaves_nothing_behind(tmp_path):
    class Broken(Recorder):
        def record_human(self, demo: HumanDemo, out_dir: str | Path) -> Path:
            Path(out_dir).mkdir()
            (Path(out_dir) / "scene.json").write_text("{}")
            raise RuntimeError("renderer died")

    cache = RecordingCache(tmp_path / "cache")
    with pytest.raises(RuntimeError, match="renderer died"):
        cache.get(Broken(), "panda", HumanDemo(task="pick"))
    assert list((tmp_path / "cache").iterdir()) == []


def test_a_robot_that_cannot_record_is_told_to_pass_a_recording(tmp_path):
    with pytest.raises(ConfigError) as info:
        RecordingCache(tmp_path).get(object(), "x", HumanDemo(task="pick"))
    assert info.value.key == "video" and "LearnConfig.video" in str(info.value)


# configuration and campaign checks ----------------------------------------------------------------------------------
def test_video_fields_are_validated_where_written():
    assert LearnConfig(task="pick").prior == "scripted"
    for bad in ({"prior": "webcam"}, {"clutter": 13}, {"clutter": -1}, {"video": ""}, {"hand_detector": ""}):
        with pytest.raises(ValidationError) as info:
            LearnConfig(task="pick", **bad)
        assert next(iter(bad)) in str(info.value)


SPEC = """
[campaign]
name = "video"
trials = 1

[base]
task = "pick"
prior = "video"
{base}

[variants.viewil]
explorer = "viewil"
"""


def check(base: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        check_plugins(parse_spec(SPEC.format(base=base), source="v.toml"), Registry())
    return info.value


def test_a_video_campaign_checks_its_detectors_extraction_thresholds_and_recording():
    check_plugins(parse_spec(SPEC.format(base=""), source="v.toml"), Registry())
    err = check('hand_detector = "glove-x"')
    assert "base.hand_detector" in str(err) and "unknown hand_detector 'glove-x'" in str(err) and "marker" in str(err)
    err = check("extraction_params = { near_on_m = -1.0 }")
    assert err.key == "base.extraction_params.near_on_m" and str(err).startswith("v.toml: base.extraction_params")
    err = check('video = "/no/such/recording"')
    assert err.key == "base.video" and "no recording folder with a scene.json" in str(err)
    err = check("object_detector_params = { palette = 5 }")
    assert "base.object_detector_params" in str(err)


def test_a_scripted_campaign_does_not_load_the_detectors():
    text = SPEC.replace('prior = "video"', 'prior = "scripted"').format(base='hand_detector = "glove-x"')
    check_plugins(parse_spec(text, source="v.toml"), Registry())
