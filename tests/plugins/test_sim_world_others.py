"""PandaWorld with the scene's other objects (distractors, another target): built as dynamic bodies where the scene
says, replaced at every reset, seen by the camera, pushed by the arm, and bit-identical whatever ran before."""

import numpy as np
import pytest
from viewil_sim import PandaWorld

from view_core.model import Plan, Scene, SceneObject

CUP = np.array([0.52, 0.04, 0.05])
ORANGE = (0.95, 0.45, 0.05, 1.0)
OTHERS = (
    SceneObject(
        name="orange_box_0", shape="box", size_m=(0.05, 0.05, 0.05), rgba=ORANGE, position_m=[0.45, -0.12, 0.025]
    ),
    SceneObject(
        name="blue_cylinder_1",
        shape="cylinder",
        size_m=(0.025, 0.04),
        rgba=(0.10, 0.25, 0.85, 1.0),
        position_m=[0.60, 0.15, 0.02],
    ),
    SceneObject(
        name="purple_sphere_2",
        shape="sphere",
        size_m=(0.025,),
        rgba=(0.55, 0.12, 0.75, 1.0),
        position_m=[0.38, 0.2, 0.025],
    ),
    SceneObject(
        name="yellow",
        shape="cylinder",
        size_m=(0.025, 0.10),
        rgba=(0.92, 0.80, 0.10, 1.0),
        position_m=[0.62, -0.18, 0.05],
        role="target",
    ),
)
SCENE = Scene(object_position_m=CUP, others=OTHERS)
#: the open hand swept low through the orange box, in -y
SWEEP = Plan(
    positions_m=[[0.45, 0.0, 0.2], [0.45, 0.0, 0.03], [0.45, -0.2, 0.03], [0.45, -0.2, 0.2]],
    gripper=[0, 0, 0, 0],
    index=[0, 1, 2, 3],
)


def positions(world):
    c, stage = world._stage.client, world._stage
    return np.array([c.getBasePositionAndOrientation(b)[0] for b in stage.others])


def test_the_others_stand_where_the_scene_says_and_are_replaced_at_every_reset(world):
    world.reset(scene=SCENE)
    n_bodies = world._stage.client.getNumBodies()
    got = positions(world)
    np.testing.assert_allclose(got[:3], [o.position_m for o in OTHERS[:3]], atol=1e-9)
    assert got[3][2] == pytest.approx(0.051)  # a second target is a cup, spawned 1 mm up as the first
    for body in world._stage.others:
        assert world._stage.client.getDynamicsInfo(body, -1)[0] > 0  # dynamic: the arm can push them
    world.reset(scene=SCENE)
    assert world._stage.client.getNumBodies() == n_bodies
    world.reset(scene=Scene(object_position_m=CUP))
    assert world._stage.client.getNumBodies() == n_bodies - len(OTHERS) and world._stage.others == []


def test_the_camera_sees_the_others_in_their_colours(world):
    world.reset(scene=SCENE)
    rgb, depth = world.render()
    for obj in OTHERS:
        top = np.asarray(obj.position_m) + [0.0, 0.0, 0.5 * (obj.size_m[-1] if obj.shape != "sphere" else 0.0)]
        u, v = np.round(world.camera.project(top[None])[0]).astype(int)
        expected = np.asarray(obj.rgba[:3]) * 255
        # the tiny renderer shades by the light's angle: the hue stays, so compare the colour's direction
        seen = rgb[v, u].astype(float)
        cosine = seen @ expected / (np.linalg.norm(seen) * np.linalg.norm(expected))
        assert cosine > 0.97, (obj.name, seen)
        # the surface seen there lies on the object, within its 5 cm size of its centre's depth
        centre = float(world.camera.depth(np.asarray(obj.position_m)[None])[0])
        assert depth[v, u] == pytest.approx(centre, abs=0.05), (obj.name, u, v)


def test_the_arm_pushes_a_distractor_and_the_judge_still_reads_the_cup(world):
    world.reset(scene=SCENE)
    result = world.execute(SWEEP)
    moved = positions(world)
    assert moved[0][1] < -0.15  # the box went with the hand, in -y
    np.testing.assert_allclose(moved[1:3], [o.position_m for o in OTHERS[1:3]], atol=1e-3)
    np.testing.assert_allclose(result.object_final_m, CUP + [0, 0, 0.001], atol=2e-3)  # the cup, not the box
    assert not result.object_lost


def test_same_scene_and_plan_give_bit_identical_rollouts_with_others_whatever_ran_before(world):
    first = (world.reset(scene=SCENE), world.execute(SWEEP, waypoint_frames=True))[1]
    first_moved = positions(world)
    world.reset(scene=Scene(object_position_m=[0.45, 0.1, 0.05]))  # none in between, then others elsewhere
    world.execute(SWEEP)
    world.reset(scene=Scene(object_position_m=CUP, others=OTHERS[1:]))
    world.execute(SWEEP)
    again = (world.reset(scene=SCENE), world.execute(SWEEP, waypoint_frames=True))[1]
    with PandaWorld() as fresh:
        fresh.reset(scene=SCENE)
        third = fresh.execute(SWEEP, waypoint_frames=True)
        fresh_moved = positions(fresh)
    for other in (again, third):
        for name in ("ee_positions_m", "object_positions_m", "holding", "object_final_m", "waypoint_rgb"):
            assert np.array_equal(getattr(first, name), getattr(other, name)), name
        assert np.array_equal(first.waypoint_depth_m, other.waypoint_depth_m)
    assert np.array_equal(first_moved, positions(world)) and np.array_equal(first_moved, fresh_moved)


def test_a_scene_without_others_after_one_with_them_is_the_fresh_worlds(world):
    bare = Scene(object_position_m=CUP)
    with PandaWorld() as fresh:
        fresh.reset(scene=bare)
        expected = fresh.execute(SWEEP, waypoint_frames=True)
    world.reset(scene=SCENE)
    world.execute(SWEEP)
    world.reset(scene=bare)
    got = world.execute(SWEEP, waypoint_frames=True)
    for name in (
        "ee_positions_m",
        "object_positions_m",
        "holding",
        "object_final_m",
        "waypoint_rgb",
        "waypoint_depth_m",
    ):
        assert np.array_equal(getattr(expected, name), getattr(got, name)), name


#: a recorded move's scene with five distractors, and a push's without any (`campaigns/video.toml`'s recordings):
#: a grasp in the second used to change the physics of the first's next rollout (pybullet's overlapping pairs,
#: docs/decisions.md#sim.sorted_pairs)
RECORDED = Scene(
    object_position_m=[0.58065576, 0.10896735, 0.05],
    others=(
        SceneObject(
            name="orange_box_0",
            shape="box",
            size_m=(0.0534, 0.0537, 0.0438),
            rgba=ORANGE,
            position_m=[0.54336, -0.1506, 0.0219],
            yaw_rad=2.6979925704567087,
        ),
        SceneObject(
            name="yellow_box_1",
            shape="box",
            size_m=(0.0452, 0.0505, 0.0463),
            rgba=(0.92, 0.8, 0.1, 1.0),
            position_m=[0.67236, -0.26259, 0.02315],
            yaw_rad=-1.31926987906023,
        ),
        SceneObject(
            name="purple_sphere_2",
            shape="sphere",
            size_m=(0.0245,),
            rgba=(0.55, 0.12, 0.75, 1.0),
            position_m=[0.63102, 0.20791, 0.0245],
        ),
        SceneObject(
            name="purple_box_3",
            shape="box",
            size_m=(0.0597, 0.0549, 0.0377),
            rgba=(0.55, 0.12, 0.75, 1.0),
            position_m=[0.30936, 0.116, 0.01885],
            yaw_rad=-1.727846602599637,
        ),
        SceneObject(
            name="blue_sphere_4",
            shape="sphere",
            size_m=(0.0297,),
            rgba=(0.1, 0.25, 0.85, 1.0),
            position_m=[0.67889, 0.28378, 0.0297],
        ),
    ),
)
RECORDED_BARE = Scene(object_position_m=[0.57400133, 0.12690133, 0.05])


def _grasp_and_carry(cup, rows=3):
    cup = np.asarray(cup)
    positions = [cup + [0, 0, 0.3], cup + [0, 0, 0.03], cup + [0.1, 0.05, 0.15]][:rows]
    return Plan(positions_m=positions, gripper=[0, 1, 1][:rows], index=list(range(rows)))


def test_a_grasp_in_a_scene_without_others_leaves_the_next_cluttered_rollout_as_it_was():
    with PandaWorld() as w:
        w.reset(scene=RECORDED)
        first = w.execute(_grasp_and_carry(RECORDED.object_position_m))
        w.reset(scene=RECORDED_BARE)
        w.execute(_grasp_and_carry(RECORDED_BARE.object_position_m, rows=2))
        w.reset(scene=RECORDED)
        again = w.execute(_grasp_and_carry(RECORDED.object_position_m))
    for name in ("ee_positions_m", "object_positions_m", "holding", "object_final_m"):
        assert np.array_equal(getattr(first, name), getattr(again, name)), name
