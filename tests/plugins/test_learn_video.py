"""Learning from a recording of a person (``LearnConfig.prior`` "video" / "video-truth") in the simulated world:
``run_trial`` and ``viewil learn --video``, the robot reset to the recording's scene.json."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from viewil_sim.renderer import EglUnavailableWarning

from view_core.cli import main
from view_core.config import LearnConfig
from view_core.demo_record import HumanDemo
from view_core.learn import DemoCache, run_trial
from view_core.prior_extract import extract_prior
from view_core.video_prior import RecordingCache, read_truth, scene_from_json

VIDEO = dict(noise_model="none", noise_std_m=0.0, object_noise_std_m=0.0, reward_unit="m")


@pytest.fixture(scope="module")
def recording(world, tmp_path_factory):
    # the robot's own camera size, so a pixel reward could use the track as it is
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EglUnavailableWarning)
        demo = HumanDemo(task="pick", clutter=2, seed=5, width_px=320, height_px=240)
        return world.record_human(demo, tmp_path_factory.mktemp("video") / "pick")


def test_a_video_prior_is_the_extraction_and_the_robot_starts_in_the_recorded_scene(world, recording):
    cache = DemoCache()
    config = LearnConfig(task="pick", prior="video", video=str(recording), explorer="viewil", **VIDEO)
    result = run_trial(config, 0, robot=world, demos=cache)
    assert result.success, result.physics_reason
    assert result.rollouts <= 5
    scene, demo = next(iter(cache._by_robot[world].values()))
    np.testing.assert_allclose(scene.object_position_m, scene_from_json(recording).object_position_m)
    found = extract_prior(recording)
    np.testing.assert_allclose(demo.prior.hand.positions_m, found.prior.hand.positions_m)
    np.testing.assert_array_equal(demo.prior.hand.contact, found.prior.hand.contact)
    # what the method saw is not the truth: the wrist and the cup are measured, off by millimetres to centimetres
    truth = read_truth(recording)
    off = np.linalg.norm(demo.prior.hand.positions_m - (truth.wrist_m - truth.hand_offset_m), axis=1)
    assert 0 < np.median(off) < 0.1


def test_the_video_truth_baseline_replays_a_perfect_prior_first_time(world, recording):
    config = LearnConfig(task="pick", prior="video-truth", video=str(recording), explorer="viewil", **VIDEO)
    result = run_trial(config, 0, robot=world)
    assert result.success and result.rollouts == 1, (result.rollouts, result.physics_reason)


def test_a_trial_records_its_own_video_once_per_seed(world, tmp_path):
    cache = DemoCache(recordings=RecordingCache(tmp_path / "recordings"))
    config = LearnConfig(task="push", prior="video-truth", explorer="viewil", clutter=1, **VIDEO)
    first = run_trial(config, 2, robot=world, demos=cache)
    again = run_trial(config.model_copy(update={"explorer": "view"}), 2, robot=world, demos=cache)
    assert cache.recordings.recorded == 1 and cache.hits == 1
    assert first.success and again.success
    (folder,) = (tmp_path / "recordings").iterdir()
    assert json.loads((folder / "scene.json").read_text())["task"] == "push"
    assert json.loads((folder / "recording.json").read_text())["provenance"]["seed"] == 2


def test_learn_video_reads_the_task_from_the_recording(recording, capsys):
    assert main(["learn", "--video", str(recording), "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["task"] == "pick" and summary["success"]
    assert main(["learn", "--video", str(recording), "--task", "push"]) == 2
    assert "the recording shows the task 'pick'" in capsys.readouterr().err


def test_learn_video_with_the_pixel_reward_learns_from_the_robots_camera(recording, capsys, monkeypatch):
    import view_core.learn as learn

    configs: list[LearnConfig] = []
    real = learn.run_trial

    def recorded(config: LearnConfig, seed: int, **kw):
        configs.append(config)
        return real(config, seed, **kw)

    monkeypatch.setattr(learn, "run_trial", recorded)
    # the spelling; from a recording alone the pixel reward is the robot camera's (no simulator state)
    assert main(["learn", "--video", str(recording), "--reward", "pixels", "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["success"]
    assert (configs[-1].observer, configs[-1].reward_unit) == ("camera", "px")
    # the 3-D reward stays on the state unless the camera is asked for
    assert main(["learn", "--video", str(recording), "--reward", "m", "--observer", "camera", "--quiet"]) == 0
    assert (configs[-1].observer, configs[-1].reward_unit) == ("camera", "m")
    assert main(["learn", "--video", str(recording), "--quiet"]) == 0
    assert (configs[-1].observer, configs[-1].reward_unit) == ("state", "m")
