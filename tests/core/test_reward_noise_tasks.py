import numpy as np
import pytest

from view_core.errors import ShapeError
from view_core.model import Demonstration, ObjectTrack, Plan, Prior, RolloutResult, Scene, TaskSpec, Trajectory
from view_core.noise import GaussianNoise, TanhField, make_noise
from view_core.reward import RewardModel
from view_core.tasks import judge


def demo_track():
    pos = np.array([[0.5, 0.0, 0.675], [0.5, 0.0, 0.675], [0.5, 0.0, 0.825]])
    px = np.array([[300.0, 200.0], [300.0, 200.0], [300.0, 120.0]])
    return ObjectTrack(tag="cup", times_s=[0, 1, 2], positions_m=pos, pixels=px)


def rollout(obj_m, obj_px, holding, *, lost=False, upright=True):
    m = len(obj_m)
    return RolloutResult(
        ee_positions_m=np.zeros((m, 3)),
        object_positions_m=obj_m,
        object_pixels=obj_px,
        holding=holding,
        object_start_m=obj_m[0],
        object_final_m=obj_m[-1],
        object_upright=upright,
        object_lost=lost,
    )


def test_reward_in_pixels_aligned_by_plan_index():
    demo = demo_track()
    plan = Plan(positions_m=np.zeros((2, 3)), gripper=[1, 1], index=[1, 2])
    obj = np.array([[0.5, 0.0, 0.675], [0.5, 0.03, 0.805]])
    px = np.array([[300.0, 200.0], [310.0, 130.0]])
    fb = RewardModel(unit="px").feedback(demo, plan, rollout(obj, px, [False, True]))
    assert np.allclose(fb.rewards, [0.0, -np.hypot(10, 10)])
    assert np.allclose(fb.object_error_m, [0.0, np.hypot(0.03, 0.02)])
    assert fb.holding.tolist() == [False, True]


def test_reward_is_bounded_for_flung_or_unseen_objects():
    demo = demo_track()
    plan = Plan(positions_m=np.zeros((3, 3)), gripper=[0, 1, 1], index=[0, 1, 2])
    obj = np.array([[0.5, 0.0, 0.675], [3.0, 4.0, -10.0], [9.0, 9.0, 9.0]])
    px = np.array([[300.0, 200.0], [np.nan, np.nan], [5000.0, 5000.0]])
    model = RewardModel(unit="px", max_px=400.0, max_m=0.5)
    fb = model.feedback(demo, plan, rollout(obj, px, [False] * 3))
    assert fb.rewards.tolist() == [0.0, -400.0, -400.0]
    assert fb.object_error_m.max() == 0.5
    lost = model.feedback(demo, plan, rollout(obj, px, [False] * 3, lost=True))
    assert lost.object_lost and lost.rewards.tolist() == [-400.0] * 3


def test_reward_metres_and_errors():
    demo = demo_track()
    plan = Plan(positions_m=np.zeros((1, 3)), gripper=[0], index=[2])
    fb = RewardModel(unit="m").feedback(demo, plan, rollout(np.array([[0.5, 0.0, 0.775]]), None, [True]))
    assert np.allclose(fb.rewards, [-0.05])
    with pytest.raises(ShapeError, match="needs pixel tracks"):
        RewardModel(unit="px").feedback(demo, plan, rollout(np.array([[0.5, 0.0, 0.775]]), None, [True]))
    with pytest.raises(ShapeError, match="out of range"):
        bad = Plan(positions_m=np.zeros((1, 3)), gripper=[0], index=[7])
        RewardModel(unit="m").feedback(demo, bad, rollout(np.zeros((1, 3)), None, [True]))
    with pytest.raises(ShapeError, match="unit"):
        RewardModel(unit="inch")


def make_demo():
    t = np.arange(0, 2.0, 0.05)
    n = t.shape[0]
    keys = np.array([0, 15, 25, n - 1])
    way = np.array([[0.3, 0.0, 1.1], [0.5, 0.1, 0.68], [0.5, 0.1, 0.85], [0.4, -0.1, 0.68]])
    pos = np.stack([np.interp(t, t[keys], way[:, a]) for a in range(3)], axis=1)
    contact = np.arange(n) >= 15
    hand = Trajectory(times_s=t, positions_m=pos, contact=contact, gripper=contact.astype(float))
    obj = ObjectTrack(tag="cup", times_s=t, positions_m=np.tile([0.5, 0.1, 0.675], (n, 1)))
    return Demonstration(
        prior=Prior(hand=hand, obj=obj),
        task=TaskSpec(kind="move", goal_m=[0.4, -0.1, 0.675]),
        scene=Scene(object_position_m=[0.5, 0.1, 0.675]),
        keyframes=keys,
        true_waypoints_m=way,
    )


def test_gaussian_noise_is_piecewise_linear_and_keeps_the_start():
    demo = make_demo()
    noise = GaussianNoise(std_m=0.1)
    off = noise.offsets(demo, np.random.default_rng(3))
    assert np.allclose(off[0], 0)
    # linear in time between keyframes: second differences vanish inside each segment
    seg = off[16:25]
    assert np.allclose(np.diff(seg, n=2, axis=0), 0, atol=1e-12)
    same = noise.distort(demo, np.random.default_rng(3)).hand.positions_m
    assert np.array_equal(same, demo.prior.hand.positions_m + off)


def test_gaussian_noise_statistics():
    # the keyframe offsets are N(0, sigma^2) per axis: check mean and std over many draws at a fixed seed.
    # 3000 draws x 3 keyframes x 3 axes = 27000 samples; the std estimate's standard error is ~0.4%, allow 3%.
    demo = make_demo()
    rng = np.random.default_rng(0)
    noise = GaussianNoise(std_m=0.15)
    draws = np.stack([noise.offsets(demo, rng)[demo.keyframes[1:]] for _ in range(3000)])
    assert abs(draws.mean()) < 0.005
    assert abs(draws.std() - 0.15) < 0.15 * 0.03


def test_tanh_field_range_over_workspace():
    grid = np.stack(
        np.meshgrid(np.linspace(0.3, 0.68, 9), np.linspace(-0.32, 0.32, 9), np.linspace(0.01, 0.4, 9)), -1
    ).reshape(-1, 3)  # the simulated world's workspace (table top at z = 0)
    mag = np.linalg.norm(TanhField().eta(grid), axis=1)
    assert 0.035 <= mag.min() <= 0.06 and 0.25 <= mag.max() <= 0.32
    assert 0.1 <= np.median(mag) <= 0.22  # spread over the range, not saturated at one corner
    demo = make_demo()
    a = TanhField().distort(demo, np.random.default_rng(0)).hand.positions_m
    b = TanhField().distort(demo, np.random.default_rng(99)).hand.positions_m
    assert np.array_equal(a, b)  # consistent: depends on position only, not on the seed
    assert np.array_equal(a[0], demo.prior.hand.positions_m[0])


def test_make_noise_rejects_unknown():
    with pytest.raises(ShapeError, match="expected one of none, gaussian, tanh"):
        make_noise("pink")  # type: ignore[arg-type]
    with pytest.raises(ShapeError, match="std_m"):
        GaussianNoise(std_m=-1)


def final_state(start, final, *, holding_end, upright=True, lost=False):
    obj = np.array([start, final])
    return RolloutResult(
        ee_positions_m=np.zeros((2, 3)),
        object_positions_m=obj,
        holding=[False, holding_end],
        object_start_m=start,
        object_final_m=final,
        object_upright=upright,
        object_lost=lost,
    )


def test_judge_pick_push_move():
    start = np.array([0.5, 0.0, 0.675])
    pick = TaskSpec(kind="pick", goal_m=start + [0, 0, 0.15])
    assert judge(pick, final_state(start, start + [0, 0, 0.12], holding_end=True))[0]
    assert not judge(pick, final_state(start, start + [0, 0, 0.03], holding_end=True))[0]
    assert not judge(pick, final_state(start, start + [0, 0, 0.12], holding_end=False))[0]
    push = TaskSpec(kind="push", goal_m=[0.5, 0.15, 0.675])
    assert judge(push, final_state(start, [0.5, 0.12, 0.675], holding_end=True))[0]
    ok, why = judge(push, final_state(start, [0.5, 0.05, 0.675], holding_end=True))
    assert not ok and "from the goal" in why
    assert not judge(push, final_state(start, [0.5, 0.15, 0.675], holding_end=True, upright=False))[0]
    move = TaskSpec(kind="move", goal_m=[0.4, -0.2, 0.675])
    assert judge(move, final_state(start, [0.41, -0.19, 0.676], holding_end=False))[0]
    assert not judge(move, final_state(start, [0.41, -0.19, 0.676], holding_end=True))[0]
    assert not judge(move, final_state(start, [0.41, -0.19, 0.676], holding_end=False, lost=True))[0]
