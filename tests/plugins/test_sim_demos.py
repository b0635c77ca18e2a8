"""PandaWorld as a Demonstrator: scripted demos that succeed physically and compress to the script's waypoints."""

import numpy as np
import pytest
from viewil_sim.demos import allocate_intervals

from view_core.model import Plan, Scene
from view_core.registry import Registry
from view_core.tasks import judge

TASKS = ("pick", "push", "move")
N_WAYPOINTS = {"pick": 3, "push": 3, "move": 4}


def record(world, task, seed):
    """(demo, the world's state right after it) for ``task`` in a scene drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    scene = world.sample_scene(task, rng)
    demo = world.demonstrate(task, scene, rng)
    return demo, world.observe()


@pytest.fixture(scope="module")
def demos(world):
    return {task: record(world, task, seed=11) for task in TASKS}


def plan_of(demo):
    hand = demo.prior.hand
    return Plan(
        positions_m=demo.true_waypoints_m, gripper=hand.gripper[demo.keyframes], index=np.arange(len(demo.keyframes))
    )


def sed_to_keyframes(times, positions, keyframes):
    """Each sample's distance to the keyframe polyline at its own time (time-synchronised)."""
    interp = np.stack([np.interp(times, times[keyframes], positions[keyframes, a]) for a in range(3)], axis=1)
    return np.linalg.norm(positions - interp, axis=1)


def check_physical_success(task, demo, after):
    """The demonstration did what its task says, judged from the cup (the world's state after the demo)."""
    obj = demo.prior.obj.positions_m
    start, goal_xy = obj[0], demo.true_waypoints_m[-1, :2]
    assert not after.lost and after.upright
    if task == "pick":
        assert obj[-1, 2] - start[2] >= 0.05 and after.position_m[2] - start[2] >= 0.05
        assert after.held
        return
    assert abs(after.position_m[2] - start[2]) < 0.02  # on the table
    assert np.linalg.norm(after.position_m[:2] - goal_xy) < 0.04
    moved = np.linalg.norm(after.position_m[:2] - start[:2])
    if task == "push":
        assert 0.08 < moved < 0.22  # goals 10-20 cm away, less the cup's slip in the grasp
        assert after.held
    else:
        assert 0.13 < moved < 0.32  # goals 15-30 cm away
        assert not after.held  # released


@pytest.mark.parametrize("task", TASKS)
def test_demo_shape_and_ground_truth(world, demos, task):
    demo, _ = demos[task]
    hand, obj = demo.prior.hand, demo.prior.obj
    assert len(hand) == 40 and np.allclose(hand.times_s, np.arange(40) / 20.0)
    k = demo.keyframes
    assert len(k) == N_WAYPOINTS[task] and k[0] == 0 and k[-1] == 39 and np.all(np.diff(k) >= 6)
    # the hand was where the script commanded at its waypoints (tracking lag and the grasp dwell: < 1.5 cm)
    assert np.all(np.linalg.norm(hand.positions_m[k] - demo.true_waypoints_m, axis=1) < 0.015)
    assert obj.tag == "cup" and np.allclose(obj.pixels, world.camera.project(obj.positions_m))
    assert demo.camera is world.camera
    assert demo.task.kind == task and np.array_equal(demo.task.goal_m, obj.positions_m[-1])
    assert demo.scene.object_position_m[2] == 0.05
    uv = obj.pixels
    assert np.all((uv[:, 0] > 0) & (uv[:, 0] < 320) & (uv[:, 1] > 0) & (uv[:, 1] < 240))


@pytest.mark.parametrize("task", TASKS)
def test_contact_starts_at_the_grasp_sample_and_lasts_to_the_end(demos, task):
    demo, _ = demos[task]
    hand, g = demo.prior.hand, int(demo.keyframes[1])
    assert not hand.contact[:g].any() and hand.contact[g:].all()
    assert np.all(hand.gripper[:g] == 0)
    if task == "move":  # released at the final sample, while the fingers still touch the cup
        assert np.all(hand.gripper[g:-1] == 1) and hand.gripper[-1] == 0
    else:
        assert np.all(hand.gripper[g:] == 1)
    # before the grasp the cup has not moved; from the grasp on it travels with the hand
    assert np.allclose(demo.prior.obj.positions_m[: g + 1], demo.prior.obj.positions_m[0], atol=2e-3)


@pytest.mark.parametrize("task", TASKS)
def test_the_hand_path_is_piecewise_linear_so_squish_e_keeps_the_script_waypoints(demos, task):
    demo, _ = demos[task]
    hand, k = demo.prior.hand, demo.keyframes
    err = sed_to_keyframes(hand.times_s, hand.positions_m, k)
    assert err.max() < 0.012  # tracking wiggle and the grasp dwell, well under SQUISH-E's 2 cm bound
    for j in range(1, len(k) - 1):  # every interior waypoint is a real corner
        without = np.delete(k, j)
        assert sed_to_keyframes(hand.times_s, hand.positions_m, without)[k[j]] > 0.05
    squishe = Registry().create("compressors", "squishe")
    assert squishe.compress(hand).tolist() == k.tolist()


@pytest.mark.parametrize("task", TASKS)
def test_demo_achieves_its_task_physically(demos, task):
    demo, after = demos[task]
    check_physical_success(task, demo, after)


@pytest.mark.parametrize("task", TASKS)
def test_executing_the_demo_waypoints_as_a_plan_succeeds(world, demos, task):
    demo, _ = demos[task]
    world.reset(scene=demo.scene)
    res = world.execute(plan_of(demo))
    ok, why = judge(demo.task, res)
    assert ok, why
    assert res.holding[2]  # the waypoint after the grasp: the cup moved with the hand
    assert not res.holding[0] and not res.object_lost


@pytest.mark.parametrize(
    ("grasp_offset_m", "end_dz_m"),
    [((0.0, 0.0, 0.0), -0.01), ((0.0, 0.0, 0.0), 0.01), ((0.01, 0.0, 0.0), 0.0), ((0.0, 0.008, 0.0), 0.0)],
)
def test_a_push_plan_with_small_offsets_still_slides_the_cup_upright(world, demos, grasp_offset_m, end_dz_m):
    # the smooth table (table_friction 0.4) lets the held cup slide instead of pivoting about the pinch
    demo, _ = demos["push"]
    plan = plan_of(demo)
    positions = plan.positions_m.copy()
    positions[1] += grasp_offset_m
    positions[-1, 2] += end_dz_m
    world.reset(scene=demo.scene)
    res = world.execute(Plan(positions_m=positions, gripper=plan.gripper, index=plan.index))
    assert res.object_upright
    ok, why = judge(demo.task, res)
    assert ok, why


def test_demonstrations_are_deterministic(world, demos):
    again, _ = record(world, "move", seed=11)
    first, _ = demos["move"]
    for a, b in [
        (first.prior.hand.positions_m, again.prior.hand.positions_m),
        (first.prior.obj.positions_m, again.prior.obj.positions_m),
        (first.prior.hand.contact, again.prior.hand.contact),
        (first.true_waypoints_m, again.true_waypoints_m),
    ]:
        assert np.array_equal(a, b)


def test_demonstrate_rejects_an_unknown_task(world):
    with pytest.raises(ValueError, match="task"):
        world.demonstrate("stack", Scene(object_position_m=[0.5, 0.0, 0.05]), np.random.default_rng(0))


def test_samples_are_shared_in_proportion_to_segment_length():
    assert allocate_intervals(np.array([0.5, 0.25]), 39).tolist() == [24, 15]  # 6 each + 27 shared 2:1
    assert allocate_intervals(np.array([1.0, 0.0, 0.0]), 39).tolist() == [27, 6, 6]  # 6 each + 21 spare
    out = allocate_intervals(np.array([0.31, 0.17, 0.23]), 39)
    assert out.sum() == 39 and out.min() >= 6 and out[0] > out[2] > out[1]
    with pytest.raises(ValueError, match="demo_samples"):
        allocate_intervals(np.ones(7), 39)


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_demos_and_their_plans_succeed_across_scenes(world, task):
    squishe = Registry().create("compressors", "squishe")
    for seed in range(6):
        demo, after = record(world, task, seed)
        check_physical_success(task, demo, after)
        assert squishe.compress(demo.prior.hand).tolist() == demo.keyframes.tolist()
        world.reset(scene=demo.scene)
        ok, why = judge(demo.task, world.execute(plan_of(demo)))
        assert ok, f"seed {seed}: {why}"
