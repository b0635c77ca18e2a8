"""view_core.camera_observer: a rollout as the robot's own camera reports it (pixels, depth, the vision grasp
signal), and the learn loop with ``observer = "camera"`` in the fake world."""

from __future__ import annotations

import importlib.metadata as md
from dataclasses import replace
from typing import ClassVar

import numpy as np
import pytest
from fake_world import FakeWorld
from plugin_fakes import EP, registry_with

from view_core.camera_observer import CameraObserver, CameraObserverConfig, object_point
from view_core.config import LearnConfig
from view_core.errors import ConfigError, PluginNotFoundError, ShapeError
from view_core.interfaces import Explorer, ObjectDetection, ObjectDetector
from view_core.learn import run_trial
from view_core.model import Plan
from view_core.registry import Registry
from view_core.testing.fake_world import CUP_RADIUS_M, TABLE_Z


class Red(ObjectDetector):
    """Every red pixel is the cup: one detection with its mask, centroid and box (a plain numpy detector)."""

    def detect(self, rgb: np.ndarray) -> list[ObjectDetection]:
        mask = (rgb[..., 0] > 150) & (rgb[..., 1] < 80) & (rgb[..., 2] < 80)
        if not mask.any():
            return []
        rows, cols = np.nonzero(mask)
        box = np.array([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1], dtype=np.float64)
        centroid = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
        return [ObjectDetection(tag="cup", box_px=box, score=1.0, mask=mask, centroid_px=centroid)]


def world() -> FakeWorld:
    w = FakeWorld()
    w.connect()
    return w


def test_object_point_finds_the_cup_centre_behind_its_top_face():
    w = world()
    cup = np.array([[0.55, -0.05, TABLE_Z]])
    rgb, depth = w.views(cup)
    (det,) = Red().detect(rgb[0])
    pixel, point = object_point(det, depth[0], w.camera)
    np.testing.assert_allclose(pixel, w.camera.project(cup)[0], atol=0.6)
    # the disc's visible width is the cup's diameter, so the centre lands one radius below the top face
    np.testing.assert_allclose(point, cup[0], atol=0.004)
    _, top = object_point(det, depth[0], w.camera, rule="surface")
    assert top[2] == pytest.approx(TABLE_Z + CUP_RADIUS_M, abs=1e-3)


def grasp_plan(cup: np.ndarray, *, offset_m: float = 0.0) -> Plan:
    """Start, grasp (at ``offset_m`` beside the cup), lift 15 cm, carry 10 cm, release."""
    grasp = cup + np.array([offset_m, 0.0, 0.0])
    rows = [cup + [0, 0, 0.3], grasp, grasp + [0, 0, 0.15], grasp + [0.1, 0, 0.15], grasp + [0.1, 0, 0.0]]
    return Plan(positions_m=np.array(rows), gripper=np.array([0, 1, 1, 1, 0.0]), index=np.arange(5))


def test_a_held_cup_follows_the_hand_and_a_missed_one_does_not():
    w = world()
    cup = np.array([0.5, 0.0, TABLE_Z])
    observer = CameraObserver(Red(), w.camera, "cup")
    plan = grasp_plan(cup)
    real = w.execute(plan, waypoint_frames=True)
    seen = observer.observe(real, plan.gripper)
    np.testing.assert_array_equal(seen.rollout.holding, real.holding)  # held at the grasp, lift and carry only
    np.testing.assert_allclose(seen.rollout.object_positions_m, real.object_positions_m, atol=0.006)
    assert not seen.occluded.any() and not seen.rollout.object_lost
    np.testing.assert_allclose(seen.rollout.object_start_m, cup, atol=0.006)
    # 4 cm beside the cup the fake gripper closes on air: the hand rises, the cup stays, nothing is held after
    miss = grasp_plan(cup, offset_m=0.04)
    real = w.execute(miss, waypoint_frames=True)
    assert not real.holding.any()
    seen = observer.observe(real, miss.gripper)
    assert not seen.rollout.holding[2:].any()


def test_a_cup_that_follows_the_hand_is_not_held_where_the_gripper_closed_fully():
    # the camera sees the cup rise and follow the hand at every closed row; the robot reports that its fingers closed
    # fully from the carry row on (the cup slipped out and the hand pushes it along): those rows hold nothing
    w = world()
    plan = grasp_plan(np.array([0.5, 0.0, TABLE_Z]))
    real = w.execute(plan, waypoint_frames=True)
    slipped = replace(real, fingers_blocked=np.array([False, True, True, False, False]))
    seen = CameraObserver(Red(), w.camera, "cup").observe(slipped, plan.gripper)
    np.testing.assert_array_equal(seen.rollout.holding, [False, True, True, False, False])
    # without the gripper's sense (or from a robot that does not report it) the camera's reading stands
    blind = CameraObserver(Red(), w.camera, "cup", CameraObserverConfig(gripper_sense=False)).observe(
        slipped, plan.gripper
    )
    np.testing.assert_array_equal(blind.rollout.holding, real.holding)
    unreported = CameraObserver(Red(), w.camera, "cup").observe(real, plan.gripper)
    np.testing.assert_array_equal(unreported.rollout.holding, real.holding)


def test_occluded_rows_take_the_nearest_seen_row_and_an_unseen_object_is_lost():
    w = world()
    plan = grasp_plan(np.array([0.5, 0.0, TABLE_Z]))
    real = w.execute(plan, waypoint_frames=True)
    rgb = real.waypoint_rgb.copy()
    rgb[2] = 128  # the arm hides the cup at the lift
    hidden = type(real)(**{**real.__dict__, "waypoint_rgb": rgb})
    seen = CameraObserver(Red(), w.camera, "cup").observe(hidden, plan.gripper)
    np.testing.assert_array_equal(seen.occluded, [False, False, True, False, False])
    np.testing.assert_allclose(seen.rollout.object_pixels[2], seen.rollout.object_pixels[1])  # the earlier on a tie
    rgb[:] = 128
    blind = type(real)(**{**real.__dict__, "waypoint_rgb": rgb})
    gone = CameraObserver(Red(), w.camera, "cup").observe(blind, plan.gripper)
    assert gone.rollout.object_lost and gone.occluded.all() and not gone.rollout.holding.any()


def test_a_rollout_without_views_is_refused_naming_the_switch():
    w = world()
    plan = grasp_plan(np.array([0.5, 0.0, TABLE_Z]))
    with pytest.raises(ShapeError, match="waypoint_frames=True"):
        CameraObserver(Red(), w.camera, "cup").observe(w.execute(plan), plan.gripper)


CAMERA = dict(observer="camera", object_detector="red", noise_std_m=0.05, object_noise_std_m=0.0)


@pytest.mark.parametrize("task", ["pick", "push", "move"])
def test_the_learn_loop_learns_from_the_camera_alone_and_counts_disagreements(task):
    reg = registry_with("object_detectors", red=Red)
    res = run_trial(LearnConfig(task=task, **CAMERA), 11, robot=FakeWorld(), registry=reg)
    assert res.success, res.summary()
    assert all(r.holding_physics is not None for r in res.log)
    agree = sum(r.holding_physics == r.holding_grasp for r in res.log)
    assert agree == len(res.log)  # the fake camera draws the cup exactly: vision and physics agree


def test_camera_observer_settings_and_detector_are_checked_before_the_first_rollout():
    reg = registry_with("object_detectors", red=Red)
    with pytest.raises(ConfigError) as info:
        bad = LearnConfig(task="pick", **{**CAMERA, "observer_params": {"reach_m": -1.0}})
        run_trial(bad, 0, robot=FakeWorld(), registry=reg)
    assert info.value.key == "observer_params" and "reach_m" in str(info.value)
    world = FakeWorld()
    with pytest.raises(PluginNotFoundError, match="unknown object_detector 'nope'"):
        run_trial(LearnConfig(task="pick", **{**CAMERA, "object_detector": "nope"}), 0, robot=world, registry=reg)
    assert world.executed == 0


def test_state_observation_is_the_default_and_records_no_physics_comparison():
    res = run_trial(LearnConfig(task="pick", noise_std_m=0.05), 11, robot=FakeWorld())
    assert LearnConfig(task="pick").observer == "state"
    assert all(r.holding_physics is None and r.occluded_rows == 0 for r in res.log)


def test_config_defaults_are_documented_values():
    cfg = CameraObserverConfig()
    assert (cfg.reach_m, cfg.follow_tol_m, cfg.object_depth_rule) == (0.08, 0.03, "centre_behind_surface")
    assert cfg.gripper_sense


def test_only_rows_that_may_touch_the_object_are_viewed_the_rest_reuse_the_start():
    w = world()
    cup = np.array([0.5, 0.0, TABLE_Z])
    observer = CameraObserver(Red(), w.camera, "cup")
    far = [cup + [-0.25, 0.3, 0.3], cup + [-0.2, 0.25, 0.35]]  # approach rows well clear of the cup
    plan = grasp_plan(cup)
    plan = Plan(
        positions_m=np.vstack([far, plan.positions_m]),
        gripper=np.r_[0.0, 0.0, plan.gripper],
        index=np.arange(len(plan) + 2),
    )
    rows = observer.rows_to_view(plan, w.home_position_m, cup, w.workspace)
    # rows 1 and 2 (the second 30 cm above the cup) stay more than clearance_m away: viewed from the grasp on
    np.testing.assert_array_equal(rows, [0, 3, 4, 5, 6])
    near = CameraObserver(Red(), w.camera, "cup", CameraObserverConfig(clearance_m=0.35))
    np.testing.assert_array_equal(near.rows_to_view(plan, w.home_position_m, cup, w.workspace), [0, 2, 3, 4, 5, 6])
    real = w.execute(plan, waypoint_frames=rows.tolist())
    np.testing.assert_array_equal(real.view_rows, rows)
    assert real.waypoint_rgb.shape[0] == rows.size
    seen = observer.observe(real, plan.gripper)
    np.testing.assert_allclose(seen.rollout.object_positions_m[1:3], seen.rollout.object_positions_m[[0, 0]])
    np.testing.assert_array_equal(seen.rollout.holding, real.holding)
    with pytest.raises(ShapeError, match="must include row 0"):
        observer.observe(
            type(real)(
                **{
                    **real.__dict__,
                    "view_rows": rows[1:],
                    "waypoint_rgb": real.waypoint_rgb[1:],
                    "waypoint_depth_m": real.waypoint_depth_m[1:],
                }
            ),
            plan.gripper,
        )


class Listening(Explorer):
    """Replays the prior and keeps every feedback it is told."""

    told: ClassVar[list] = []

    def _ask(self) -> Plan:
        h = self.problem.subtask.prior.hand
        return Plan(positions_m=h.positions_m, gripper=h.gripper, index=np.arange(len(h)))

    def _tell(self, feedback) -> None:
        Listening.told.append(feedback)

    @property
    def done(self) -> bool:
        return False

    @property
    def phase(self) -> str:
        return "grasp"

    @property
    def solution(self) -> Plan | None:
        return None


class Flinging(FakeWorld):
    """The simulator says the object left the workspace; the camera still sees it on the table."""

    def execute(self, plan, *, render=False, waypoint_frames=False):
        return replace(super().execute(plan, render=render, waypoint_frames=waypoint_frames), object_lost=True)


def test_with_the_camera_the_explorer_is_told_what_the_camera_saw_not_the_simulators_verdict():
    extra = {"viewil.object_detectors": [EP("red", Red)], "viewil.explorers": [EP("listening", Listening)]}
    reg = Registry(entry_points=lambda group: list(md.entry_points(group=group)) + extra.get(group, []))
    Listening.told = []
    config = LearnConfig(task="pick", explorer="listening", budget=2, **CAMERA)
    res = run_trial(config, 0, robot=Flinging(), registry=reg)
    assert res.object_lost_rollouts == 2  # the evaluation counts the simulator's verdict
    assert len(Listening.told) == 2 and not any(fb.object_lost for fb in Listening.told)
    Listening.told = []
    run_trial(config.model_copy(update={"observer": "state"}), 0, robot=Flinging(), registry=reg)
    assert all(fb.object_lost for fb in Listening.told)  # the state observer passes the simulator's on
