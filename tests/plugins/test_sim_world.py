"""PandaWorld as a Robot: lifecycle, config, camera, workspace, plan execution semantics and determinism."""

import itertools
from pathlib import Path

import numpy as np
import pytest
from viewil_sim import PandaWorld, SimConfig
from viewil_sim.control import segment_steps
from viewil_sim.world import HOME_POSITION_M, WORKSPACE_LOWER_M, WORKSPACE_UPPER_M

from view_core.errors import ConfigError, RobotNotConnectedError, ShapeError
from view_core.interfaces import Demonstrator, Robot
from view_core.model import Plan, Scene, TaskSpec
from view_core.registry import Registry
from view_core.tasks import judge

CUP = np.array([0.5, 0.0, 0.05])
GRASP_Z = 0.07  # the cup's centre + 2 cm: the palm clears the rim


def pick_plan(cup_xy=(0.5, 0.0), *, dy=0.0):
    x, y = cup_xy
    return Plan(
        positions_m=[[x - 0.08, y, 0.32], [x, y + dy, GRASP_Z], [x, y + dy, GRASP_Z + 0.15]],
        gripper=[0, 1, 1],
        index=[0, 1, 2],
    )


def run(world, plan, scene=None, **kw):
    world.reset(scene=scene or Scene(object_position_m=CUP))
    return world.execute(plan, **kw)


def assert_same_rollout(a, b):
    for name in ("ee_positions_m", "object_positions_m", "holding", "object_start_m", "object_final_m"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(a.object_pixels, b.object_pixels, equal_nan=True)
    assert (a.object_upright, a.object_lost, a.sim_steps, a.duration_s) == (
        b.object_upright,
        b.object_lost,
        b.sim_steps,
        b.duration_s,
    )


# construction and lifecycle ------------------------------------------------------------------------------------
def test_registered_under_its_entry_point():
    assert Registry().load("robots", "pybullet-panda") is PandaWorld
    assert issubclass(PandaWorld, Robot) and issubclass(PandaWorld, Demonstrator)


def test_construction_validates_and_does_no_io():
    w = PandaWorld(speed_mps=0.3, image_width_px=64, image_height_px=48)
    assert w.config.speed_mps == 0.3 and w._stage is None
    assert w.camera.width_px == 64 and w.camera.height_px == 48
    with pytest.raises(ConfigError, match="speed_mps"):
        PandaWorld(speed_mps=-1.0)
    with pytest.raises(ConfigError, match="ik_every_steps"):
        PandaWorld(ik_every_steps=0)
    with pytest.raises(ConfigError, match="demo_hz"):
        PandaWorld(demo_hz=7.0)
    with pytest.raises(ConfigError, match="camera_eye_m"):
        PandaWorld(camera_eye_m=(1.0, 2.0))
    with pytest.raises(ConfigError, match="cup_radius_m"):
        PandaWorld(cup_radius_m=0.045)
    with pytest.raises(ConfigError, match="unknown parameter"):
        PandaWorld(no_such_knob=1)
    assert SimConfig().demo_steps_per_sample == 12


def test_use_before_connect_and_after_close_says_call_connect():
    w = PandaWorld()
    calls = [
        lambda: w.reset(),
        lambda: w.execute(pick_plan()),
        lambda: w.home(),
        lambda: w.observe(),
        lambda: w.hand_position_m(),
        lambda: w.render(),
        lambda: w.time_bare_physics(10),
        lambda: w.demonstrate("pick", w.default_scene(), np.random.default_rng(0)),
    ]
    for call in calls:
        with pytest.raises(RobotNotConnectedError, match=r"call connect\(\) first"):
            call()
    w.connect()
    urdf = Path(w._stage._cup_urdf)
    assert urdf.exists() and "<cylinder" in urdf.read_text()
    w.close()
    w.close()  # safe twice
    assert not urdf.exists()  # the generated cup URDF goes with the world
    with pytest.raises(RobotNotConnectedError, match=r"call connect\(\) first"):
        w.reset()


def test_connect_is_idempotent_and_context_manager_closes():
    with PandaWorld() as w:
        stage = w._stage
        w.connect()
        assert w._stage is stage
        w.reset(seed=3)
        assert np.allclose(w.observe().position_m[:2], [0.5, 0.0])
    assert w._stage is None
    w.connect()  # a closed world can be connected again: a fresh client
    assert w.observe().upright
    w.close()


def test_reset_places_the_cup_standing_where_the_scene_says(world):
    world.reset(scene=Scene(object_position_m=[0.45, -0.1, 0.3]))  # z is ignored: it stands on the table
    state = world.observe()
    assert np.allclose(state.position_m, [0.45, -0.1, 0.051], atol=1e-6)
    assert state.upright and not state.lost and not state.held
    world.reset()  # no scene: the last one again
    assert np.allclose(world.observe().position_m[:2], [0.45, -0.1], atol=1e-6)
    assert np.allclose(world.scene.object_position_m, [0.45, -0.1, 0.3])


def test_home_position_is_where_the_ready_pose_puts_the_hand(world):
    world.reset()
    assert np.allclose(world.hand_position_m(), world.home_position_m, atol=1e-4)
    run(world, pick_plan())
    assert not np.allclose(world.hand_position_m(), world.home_position_m, atol=0.05)
    cup_before = world.observe().position_m
    world.home()  # the arm only: the lifted cup is let go of where it was
    assert np.allclose(world.hand_position_m(), HOME_POSITION_M, atol=1e-4)
    assert np.allclose(world.observe().position_m, cup_before)


# camera and workspace ------------------------------------------------------------------------------------------
def test_camera_sees_the_whole_workspace(world):
    cam = world.camera
    corners = np.array(list(itertools.product(*zip(WORKSPACE_LOWER_M, WORKSPACE_UPPER_M, strict=True))))
    uv = cam.project(corners)
    assert np.all(np.isfinite(uv))
    assert np.all((uv[:, 0] > 0) & (uv[:, 0] < cam.width_px) & (uv[:, 1] > 0) & (uv[:, 1] < cam.height_px))
    assert np.all(cam.depth(corners) > 0.3)


def test_rendered_cup_lies_where_the_camera_model_projects_it(world):
    cam = world.camera
    for xy in [(0.5, 0.0), (0.42, 0.18), (0.6, -0.2)]:
        world.reset(scene=Scene(object_position_m=[*xy, 0.05]))
        rgb, depth = world.render()
        assert rgb.shape == (cam.height_px, cam.width_px, 3) and rgb.dtype == np.uint8
        r = rgb.astype(int)
        ys, xs = np.nonzero((r[:, :, 0] > r[:, :, 1] + 60) & (r[:, :, 0] > r[:, :, 2] + 60))  # the red cup
        centre = world.observe().position_m
        u, v = cam.project(centre)[0]
        # the blob's centre is the projected centre up to its visible top face and pixel rounding (~2 px)
        assert abs((xs.min() + xs.max() + 1) / 2 - u) < 2.0
        assert abs((ys.min() + ys.max() + 1) / 2 - v) < 2.0
        # the depth image there hits the cup's front: between the centre's depth less the radius and the centre
        d = float(depth[int(v), int(u)])
        assert cam.depth(centre)[0] - 0.05 < d < cam.depth(centre)[0]


def test_workspace_is_the_reachable_box_over_the_table(world):
    ws = world.workspace
    assert np.allclose(ws.lower, WORKSPACE_LOWER_M) and np.allclose(ws.upper, WORKSPACE_UPPER_M)
    assert ws.lower[2] == pytest.approx(0.01)  # lower grasp targets are blocked by the table


def test_waypoints_outside_the_workspace_are_clipped(world):
    plan = Plan(positions_m=[[0.5, 0.0, 5.0], [-3.0, 0.0, 0.2]], gripper=[0, 0], index=[0, 1])
    res = run(world, plan)
    assert res.info["clipped"] == [True, True]
    assert np.allclose(res.ee_positions_m[0], [0.5, 0.0, WORKSPACE_UPPER_M[2]], atol=0.01)
    assert np.allclose(res.ee_positions_m[1], [WORKSPACE_LOWER_M[0], 0.0, 0.2], atol=0.01)
    assert not res.object_lost and np.allclose(res.object_final_m, res.object_start_m, atol=1e-3)


def test_segment_duration_follows_the_speed_limit_with_a_cap():
    assert segment_steps(0.0, 0.4, 3.0) == 0
    assert segment_steps(0.4, 0.4, 3.0) == 240  # 1 s at 240 Hz
    assert segment_steps(100.0, 0.4, 3.0) == 720  # capped at 3 s
    assert segment_steps(1e-3, 0.4, 3.0) == 1


# execution ---------------------------------------------------------------------------------------------------
def test_a_pick_plan_lifts_and_holds_the_cup(world):
    res = run(world, pick_plan())
    assert res.holding.tolist() == [False, True, True]
    assert res.fingers_blocked.tolist() == [False, True, True]  # the gripper's own sense: the fingers met the cup
    assert res.object_positions_m[2, 2] - res.object_start_m[2] > 0.12
    assert res.object_upright and not res.object_lost and res.info["final_holding"]
    assert res.info["guard_stops"] == []
    ok, why = judge(TaskSpec(kind="pick", goal_m=CUP + np.array([0, 0, 0.15])), res)
    assert ok, why
    # the pick plan's cost, for the performance targets: ~500 physics steps, reported in simulated seconds too
    assert 400 < res.sim_steps < 600 and res.duration_s == pytest.approx(res.sim_steps / 240)
    assert np.allclose(res.object_pixels, world.camera.project(res.object_positions_m))


@pytest.mark.parametrize("dy", [-0.01, -0.005, 0.005, 0.01])
def test_a_grasp_off_the_axis_within_the_tolerance_lifts_the_cup(world, dy):
    # r = 2.5 cm in the 8 cm opening: across the axis the open fingers clear the rim up to |dy| ~1 cm (sweep in
    # SimConfig's docstring); at 2 cm a finger lands on the rim (the guard test below)
    res = run(world, pick_plan(dy=dy))
    assert res.holding.tolist() == [False, True, True] and res.info["guard_stops"] == []
    assert res.object_positions_m[2, 2] - res.object_start_m[2] > 0.12 and res.object_upright


def test_the_table_top_is_smooth_and_the_cup_a_5_cm_espresso_cup(world):
    world.reset(scene=Scene(object_position_m=CUP))
    stage = world._stage
    assert stage.client.getDynamicsInfo(stage.table, -1)[1] == pytest.approx(0.4)
    lo, hi = stage.client.getAABB(stage.cup)
    assert 0.05 <= hi[0] - lo[0] <= 0.055  # 5 cm plus pybullet's collision margin
    with pytest.raises(ConfigError, match="table_friction"):
        PandaWorld(table_friction=0.0)


def test_a_grasp_far_from_the_cup_does_not_hold_it_or_move_it(world):
    res = run(world, pick_plan((0.5, 0.2)))
    assert not res.holding.any() and not res.info["final_holding"]
    assert not res.fingers_blocked.any()  # closed on air: the fingers closed fully
    assert np.allclose(res.object_final_m, res.object_start_m, atol=1e-3)
    assert res.object_upright and not res.object_lost


def test_a_finger_on_the_rim_trips_the_guard_and_the_cup_stays_put(world):
    res = run(world, pick_plan(dy=0.02))  # the left finger lands on the rim instead of beside the cup
    assert res.info["guard_stops"] == [1]
    assert not res.holding[2]
    assert res.object_upright and not res.object_lost
    assert abs(res.object_final_m[2] - res.object_start_m[2]) < 0.01


def test_a_release_opens_and_retreats_so_the_cup_stays_placed(world):
    plan = Plan(
        positions_m=[[0.42, 0.0, 0.32], [0.5, 0.0, GRASP_Z], [0.5, 0.1, 0.2], [0.5, 0.2, GRASP_Z + 0.003]],
        gripper=[0, 1, 1, 0],
        index=[0, 1, 2, 3],
    )
    res = run(world, plan)
    assert res.holding.tolist() == [False, True, True, False]
    assert np.allclose(res.object_final_m[:2], [0.5, 0.2], atol=0.02)
    assert res.object_upright and abs(res.object_final_m[2] - res.object_start_m[2]) < 0.005
    # a release row is sampled after the retreat, so the hand is ~10 cm above where it let go
    assert res.ee_positions_m[-1, 2] == pytest.approx(GRASP_Z + 0.003 + 0.10, abs=0.01)
    ok, why = judge(TaskSpec(kind="move", goal_m=[0.5, 0.2, 0.05]), res)
    assert ok, why


def test_a_release_high_above_the_table_drops_the_cup_unless_it_is_placed_first(world):
    # the release row 15 cm up: with place_before_release (the default) the hand first goes straight down to the
    # carry floor (the cup 0.5 cm over the table) and sets it down where the row is; opened there, the cup falls
    plan = Plan(
        positions_m=[[0.42, 0.0, 0.32], [0.5, 0.0, GRASP_Z], [0.5, 0.1, 0.2], [0.5, 0.2, GRASP_Z + 0.15]],
        gripper=[0, 1, 1, 0],
        index=[0, 1, 2, 3],
    )
    assert SimConfig().place_before_release
    placed = run(world, plan)
    with PandaWorld(place_before_release=False) as w:
        dropped = run(w, plan)
    cfg = SimConfig()
    assert placed.holding.tolist() == [False, True, True, False]
    assert placed.object_upright and np.allclose(placed.object_final_m[:2], [0.5, 0.2], atol=0.02)
    assert abs(placed.object_final_m[2] - placed.object_start_m[2]) < 0.005
    # the hand let go at the carry floor and retreated from there, not from the row 15 cm up (1.5 cm: the grasp's
    # guard stop and the IK's tracking move the hand's height by up to ~1 cm)
    retreat, floor = cfg.retreat_height_m, GRASP_Z + cfg.carry_clearance_m
    assert placed.ee_positions_m[-1, 2] == pytest.approx(floor + retreat, abs=0.015)
    assert dropped.ee_positions_m[-1, 2] == pytest.approx(GRASP_Z + 0.15 + retreat, abs=0.015)
    assert not dropped.object_upright  # opened where the row is, the cup fell 15 cm and lies on its side


def test_a_plan_that_starts_with_the_cup_held_and_releases_it_opens_in_place():
    # no grasp in this plan, so no carry floor to set the cup down at: the release opens where its row is
    with PandaWorld() as w:
        held = run(w, pick_plan())
        assert held.holding[-1]
        res = w.execute(Plan(positions_m=[[0.5, 0.1, 0.2]], gripper=[0], index=[0]))
    assert not res.holding[-1] and np.all(np.isfinite(res.ee_positions_m))


def test_the_grasp_goes_on_once_the_fingers_have_stopped():
    # at most close_s, at least close_min_s: with both at 0.5 s every grasp waits the full 0.5 s (120 steps)
    with PandaWorld() as quick, PandaWorld(close_min_s=0.5) as full:
        a, b = run(quick, pick_plan()), run(full, pick_plan())
        missed_a, missed_b = run(quick, pick_plan((0.5, 0.2))), run(full, pick_plan((0.5, 0.2)))
    assert a.holding.tolist() == b.holding.tolist() == [False, True, True]
    assert 40 <= b.sim_steps - a.sim_steps <= 100  # measured 68: the fingers rest on the cup after ~0.22 s
    assert np.allclose(a.object_positions_m[2], b.object_positions_m[2], atol=0.005)
    # fingers closing on nothing come to rest at their limit later (measured 24 steps saved: ~0.4 s)
    assert 0 < missed_b.sim_steps - missed_a.sim_steps < b.sim_steps - a.sim_steps
    assert not missed_a.holding.any()
    with pytest.raises(ConfigError, match="close_min_s"):
        PandaWorld(close_min_s=0.6)


def test_a_release_row_is_sampled_once_the_cup_has_settled(world):
    plan = Plan(
        positions_m=[[0.42, 0.0, 0.32], [0.5, 0.0, GRASP_Z], [0.5, 0.2, GRASP_Z + 0.003]],
        gripper=[0, 1, 0],
        index=[0, 1, 2],
    )
    res = run(world, plan)
    # the hand held still settle_s after the retreat before the sample, and not again after the last row
    assert np.allclose(res.object_positions_m[-1], res.object_final_m, atol=1e-4)
    assert not res.holding[-1] and res.object_upright


def test_the_last_row_is_sampled_at_rest_whatever_its_gripper(world):
    # the hand holds still settle_s at the last row before its sample (a pushed or carried cup still swings on
    # arrival), so the sample is the final state, also for a held row; the rollout takes no longer for it
    res = run(world, pick_plan())
    assert np.array_equal(res.object_positions_m[-1], res.object_final_m)
    assert res.holding[-1] and res.info["final_holding"]
    push = Plan(
        positions_m=[[0.40, 0.0, 0.32], [0.40, 0.0, 0.06], [0.47, 0.0, 0.06]], gripper=[0, 0, 0], index=[0, 1, 2]
    )
    res = run(world, push)
    assert np.array_equal(res.object_positions_m[-1], res.object_final_m)
    assert res.object_final_m[0] > CUP[0] + 0.01  # the cup was pushed, and sampled where it came to rest


@pytest.mark.parametrize("clearance", [0.0, 0.005])
def test_a_held_cup_is_carried_clear_of_the_table(clearance):
    plan = Plan(
        positions_m=[[0.42, 0.0, 0.32], [0.5, 0.0, GRASP_Z], [0.5, 0.15, 0.0]],  # the last row is under the table
        gripper=[0, 1, 1],
        index=[0, 1, 2],
    )
    with PandaWorld(carry_clearance_m=clearance) as w:
        res = run(w, plan)
    rise = res.object_positions_m[2, 2] - res.object_start_m[2]
    assert res.holding[2] and res.object_upright
    assert rise == pytest.approx(clearance, abs=0.002)  # the cup's base clears the table by the clearance
    assert np.allclose(res.object_positions_m[2, :2], [0.5, 0.15], atol=0.02)


def test_leaving_a_grasp_that_presses_the_cup_down_lifts_it_before_carrying_it(world):
    # a grasp aimed below the cup's centre: the guard stops the hand with the palm on the rim, pressing the cup into
    # the table with tens of newtons; dragged sideways like that, its base friction swings it about the pinch axis
    # (in 6 of 750 push trials it tipped past 20 degrees). The next row is beside it, below the carry floor.
    cup = np.array([0.462, -0.110, 0.05])
    plan = Plan(
        positions_m=[[0.385, -0.11, 0.379], [0.456, -0.099, 0.043], [0.599, -0.059, 0.067]],
        gripper=[0, 1, 1],
        index=[0, 1, 2],
    )
    world.reset(scene=Scene(object_position_m=cup))
    stage = world._stage
    pressed_while_carried = []

    def watch():
        hand_x = stage.arm.ee_position()[0]
        if stage.arm.closed and hand_x > 0.46:  # on the way to the last row
            table = stage.client.getContactPoints(bodyA=stage.cup, bodyB=stage.table)
            pressed_while_carried.append(sum(p[9] for p in table))

    stage.driver.frame_every, stage.driver.on_frame = 1, watch
    try:
        res = world.execute(plan)
    finally:
        stage.driver.on_frame = None
    assert res.info["guard_stops"] == [1]
    assert pressed_while_carried and max(pressed_while_carried) == 0.0  # lifted clear before it moved sideways
    assert res.holding[2] and res.object_upright
    assert res.object_positions_m[2, 2] - res.object_start_m[2] > 0.002


def test_render_gives_frames_at_the_render_rate():
    with PandaWorld(image_width_px=64, image_height_px=48, render_hz=10.0) as w:
        w.reset()
        res = w.execute(Plan(positions_m=[[0.4, 0.1, 0.3]], gripper=[0], index=[0]), render=True)
        assert res.frames is not None and res.frames.dtype == np.uint8
        assert res.frames.shape == (1 + res.sim_steps // 24, 48, 64, 3)  # one at the start, then every 24 steps
        assert w.execute(Plan(positions_m=[[0.4, 0.1, 0.3]], gripper=[0], index=[0])).frames is None


def test_same_scene_and_plan_give_bit_identical_rollouts_whatever_ran_before(world):
    scene = Scene(object_position_m=[0.47, 0.06, 0.05])
    plan = pick_plan((0.47, 0.06))
    first = run(world, plan, scene)
    run(world, pick_plan((0.5, 0.0), dy=0.02), Scene(object_position_m=CUP))  # a guarded stop in between
    run(world, pick_plan((0.55, -0.1)), Scene(object_position_m=[0.55, -0.1, 0.05]))
    again = run(world, plan, scene)
    assert_same_rollout(first, again)
    with PandaWorld() as fresh:
        assert_same_rollout(first, run(fresh, plan, scene))


def test_time_bare_physics_steps_the_same_scene_and_leaves_it_reset(world):
    world.reset(scene=Scene(object_position_m=[0.45, 0.1, 0.05]))
    seconds = world.time_bare_physics(240)
    assert isinstance(seconds, float) and seconds > 0
    state = world.observe()
    assert np.allclose(state.position_m, [0.45, 0.1, 0.051], atol=1e-6)
    with pytest.raises(ShapeError, match="n_steps"):
        world.time_bare_physics(-1)


# scenes --------------------------------------------------------------------------------------------------------
def test_sample_scene_is_uniform_over_the_cup_region_and_seeded(world):
    scenes = [world.sample_scene("push", np.random.default_rng(s)) for s in range(200)]
    xyz = np.array([s.object_position_m for s in scenes])
    assert np.all((xyz[:, 0] >= 0.40) & (xyz[:, 0] <= 0.60) & (np.abs(xyz[:, 1]) <= 0.20))
    assert np.all(xyz[:, 2] == 0.05)
    # uniform: each half of the region gets its share (binomial, n = 200: 60..140 is beyond 5 sigma)
    assert 60 < np.sum(xyz[:, 0] < 0.5) < 140 and 60 < np.sum(xyz[:, 1] < 0.0) < 140
    a = world.sample_scene("move", np.random.default_rng(7)).object_position_m
    b = world.sample_scene("move", np.random.default_rng(7)).object_position_m
    assert np.array_equal(a, b)
    with pytest.raises(ShapeError, match="task"):
        world.sample_scene("stack", np.random.default_rng(0))
