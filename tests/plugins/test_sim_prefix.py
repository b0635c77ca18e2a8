"""The prefix snapshots: a plan that shares its first rows with an earlier one resumes there, bit for bit."""

import numpy as np
import pytest
from viewil_sim import PandaWorld
from viewil_sim.prefix import PrefixCache, prefix_keys

from view_core.model import Plan, Scene, SceneObject

CUP = (0.5, 0.0)
SCENE = Scene(object_position_m=[*CUP, 0.05])
OTHERS = Scene(
    object_position_m=[*CUP, 0.05],
    others=[
        SceneObject(
            name="orange_box_0",
            shape="box",
            size_m=(0.05, 0.05, 0.05),
            rgba=(1, 0.5, 0, 1),
            position_m=[0.45, -0.12, 0.025],
        ),
        SceneObject(
            name="blue_cylinder_1",
            shape="cylinder",
            size_m=(0.025, 0.04),
            rgba=(0, 0, 1, 1),
            position_m=[0.58, 0.1, 0.02],
        ),
    ],
)


def move_plan(*, grasp_dz=0.0, carry=(0.45, 0.12, 0.15), place=(0.42, 0.15, 0.07)):
    """Start, grasp, carry, release, and a row after: every kind of row the rollout loop has."""
    x, y = CUP
    return Plan(
        positions_m=[[x - 0.08, y, 0.32], [x, y, 0.07 + grasp_dz], list(carry), list(place), [0.42, 0.15, 0.2]],
        gripper=[0, 1, 1, 0, 0],
        index=[0, 1, 2, 3, 4],
    )


def run(world, plan, scene=SCENE, **kw):
    world.reset(scene=scene)
    return world.execute(plan, **kw)


def assert_identical(a, b):
    for name in (
        "ee_positions_m",
        "object_positions_m",
        "holding",
        "fingers_blocked",
        "object_start_m",
        "object_final_m",
    ):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert (a.object_upright, a.object_lost, a.sim_steps, a.duration_s) == (
        b.object_upright,
        b.object_lost,
        b.sim_steps,
        b.duration_s,
    )
    assert a.info["final_tilt_deg"] == b.info["final_tilt_deg"]
    assert a.info["guard_stops"] == b.info["guard_stops"]
    for name in ("waypoint_rgb", "waypoint_depth_m"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None) and (x is None or np.array_equal(x, y)), name


@pytest.mark.parametrize("scene", [SCENE, OTHERS], ids=["cup", "cup and two others"])
@pytest.mark.parametrize("frames", [False, True], ids=["no views", "waypoint views"])
def test_a_plan_sharing_its_first_rows_resumes_there_and_matches_a_fresh_world(scene, frames):
    first = move_plan()
    later = [
        move_plan(carry=(0.47, 0.1, 0.12)),  # shares the start and the grasp: resumes after the start
        move_plan(carry=(0.47, 0.1, 0.12), place=(0.4, 0.18, 0.08)),  # shares the carry too: after the grasp
        move_plan(grasp_dz=-0.06),  # a grasp pressed onto the table: shares the start only
        move_plan(),  # the first plan again: after the grasp (where the first later plan left it)
        move_plan(),  # and again: after every row but the last (where the one before ended)
    ]
    with PandaWorld() as cached:
        run(cached, first, scene, waypoint_frames=frames)
        resumed = [run(cached, p, scene, waypoint_frames=frames) for p in later]
    assert [r.info["resumed_rows"] for r in resumed] == [1, 2, 1, 2, 4]
    assert all(0 < r.info["resumed_steps"] < r.sim_steps for r in resumed)
    for plan, got in zip(later, resumed, strict=True):
        with PandaWorld() as fresh:
            want = run(fresh, plan, scene, waypoint_frames=frames)
        assert want.info["resumed_rows"] == 0
        assert_identical(got, want)


def test_what_ran_in_between_does_not_change_a_resumed_rollout(world):
    plan = move_plan(carry=(0.46, 0.08, 0.14))
    run(world, move_plan(), SCENE)
    a = run(world, plan, SCENE)
    # other plans of the same scene, with other first rows, then the same plan
    run(world, move_plan(grasp_dz=0.02, carry=(0.5, -0.1, 0.2)), SCENE)
    run(world, Plan(positions_m=[[0.4, 0.1, 0.3], [0.5, 0.0, 0.07]], gripper=[0, 1], index=[0, 1]), SCENE)
    b = run(world, plan, SCENE)
    c = run(world, plan, SCENE)
    assert (a.info["resumed_rows"], b.info["resumed_rows"], c.info["resumed_rows"]) == (1, 2, 4)
    assert_identical(a, b)
    assert_identical(a, c)


def test_a_new_scene_drops_the_snapshots_and_a_rendered_rollout_neither_resumes_nor_saves(world):
    run(world, move_plan(), SCENE)
    assert len(world._stage.prefixes) > 0
    other = Scene(object_position_m=[0.45, 0.05, 0.05])
    res = run(world, move_plan(), other)
    assert res.info["resumed_rows"] == 0
    world._stage.prefixes.clear()
    video = run(world, move_plan(), other, render=True)
    assert video.info["resumed_rows"] == 0 and len(world._stage.prefixes) == 0
    assert run(world, move_plan(), other).info["resumed_rows"] == 0


def test_a_plan_run_without_a_reset_first_neither_resumes_nor_saves(world):
    run(world, move_plan(), SCENE)
    kept = len(world._stage.prefixes)
    again = world.execute(move_plan())  # from where the last plan left the world, not from a reset
    assert again.info["resumed_rows"] == 0 and len(world._stage.prefixes) == kept
    assert run(world, move_plan(), SCENE).info["resumed_rows"] == 1
    assert run(world, move_plan(), SCENE).info["resumed_rows"] == 4


def test_the_cache_keeps_at_most_its_capacity_the_last_used_last_dropped(world):
    cache: PrefixCache = world._stage.prefixes
    cache.clear()
    old, cache.capacity = cache.capacity, 2
    carries = [(0.45, 0.1 - 0.05 * k, 0.15) for k in range(4)]
    try:
        for carry in carries:
            run(world, move_plan(carry=carry), SCENE)
            run(world, move_plan(carry=carry), SCENE)  # saves where the first ended
        assert len(cache) == 2
        # every plan resumed after the grasp, so that snapshot stays; the second plan's end was dropped
        assert run(world, move_plan(carry=carries[3]), SCENE).info["resumed_rows"] == 4
        assert run(world, move_plan(carry=carries[1]), SCENE).info["resumed_rows"] == 2
    finally:
        cache.capacity = old


def test_a_snapshot_is_saved_after_the_first_row_and_where_a_plan_leaves_the_rows_run_before(world):
    cache: PrefixCache = world._stage.prefixes
    keys = [bytes([k]) for k in range(4)]
    cache.clear()
    assert [cache.wanted(keys, i) for i in range(4)] == [True, False, False, False]  # nothing ran before
    cache.clear()
    for i in range(4):
        cache.wanted(keys, i)
    assert [cache.wanted(keys, i) for i in range(4)] == [False, False, False, True]  # ran before: at its end
    other = keys[:2] + [b"x", b"y"]
    assert [cache.wanted(other, i) for i in range(4)] == [False, True, False, False]  # leaves it after row 1
    cache.clear()


def test_prefix_keys_name_rows_gripper_views_and_workspace():
    pos = np.arange(12, dtype=float).reshape(4, 3)
    grip = np.array([0.0, 1.0, 1.0, 0.0])
    viewed = np.zeros(4, dtype=bool)
    keys = prefix_keys(pos, grip, viewed, grasp_check=False, workspace=b"w")
    assert len(keys) == 3 and len(set(keys)) == 3  # the last row is never a prefix
    moved = pos.copy()
    moved[2, 0] += 1e-12
    other = prefix_keys(moved, grip, viewed, grasp_check=False, workspace=b"w")
    assert other[:2] == keys[:2] and other[2] != keys[2]
    assert prefix_keys(pos, grip, viewed, grasp_check=True, workspace=b"w")[0] != keys[0]
    assert prefix_keys(pos, grip, viewed, grasp_check=False, workspace=b"v")[0] != keys[0]
    seen = viewed.copy()
    seen[0] = True
    assert prefix_keys(pos, grip, seen, grasp_check=False, workspace=b"w")[0] != keys[0]


def test_a_video_rollout_moves_as_the_same_plan_without_one(world):
    plan = move_plan(carry=(0.44, 0.05, 0.18))
    world._stage.prefixes.clear()
    video = run(world, plan, SCENE, render=True)
    with PandaWorld() as fresh:
        run(fresh, move_plan(carry=(0.44, 0.05, 0.18)), SCENE)  # leaves a snapshot after the start
        resumed = run(fresh, plan, SCENE)
    assert resumed.info["resumed_rows"] == 1 and video.info["resumed_rows"] == 0
    assert video.frames is not None
    assert_identical(video, resumed)
