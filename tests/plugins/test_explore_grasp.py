import numpy as np
import pytest
from explore_fakes import ScriptedOptimizer
from scipy.stats import chisquare
from viewil_explore.grasp import BoxGraspSearch, CVTGraspSearch, exploit_weights, explore_probability
from viewil_explore.regions import local_box
from viewil_explore.task import TaskSearch

from view_core.errors import AskTellOrderError
from view_core.interfaces import Sampler
from view_core.model import Box

BOX = Box(lower=np.array([0.3, -0.1, 0.63]), upper=np.array([0.6, 0.2, 0.8]))
ORIGIN = np.array([0.35, 0.15, 0.7])
R0 = -0.1


class FirstSampler(Sampler):
    """Always the first unvisited row, recording what it was shown."""

    def __init__(self):
        self.calls = []

    def select(self, unvisited, visited):
        self.calls.append((unvisited.copy(), visited.copy()))
        return 0


class Factory:
    """Makes ScriptedOptimizers that step +1 cm in x each ask, recording (bounds, x0, optimizer)."""

    def __init__(self):
        self.made = []

    def __call__(self, bounds, x0):
        opt = ScriptedOptimizer(bounds, seed=0, x0=x0, steps=[np.array([0.01 * (i + 1), 0, 0]) for i in range(50)])
        self.made.append((bounds, np.array(x0), opt))
        return opt


def search(centroids, *, alpha=0.005, gamma=10.0, seed=0, objective="reward", sampler=None, factory=None, first_m=None):
    return CVTGraspSearch(
        box=BOX,
        centroids=centroids,
        origin_m=ORIGIN,
        origin_reward=R0,
        reward_scale=abs(R0),
        sampler=sampler or FirstSampler(),
        make_optimizer=factory or Factory(),
        rng=np.random.default_rng(seed),
        alpha=alpha,
        gamma=gamma,
        epsilon_m=0.05,
        objective=objective,
        first_m=first_m,
    )


def explore(s, rewards):
    """Visit the next centroids with these rewards (alpha raised meanwhile so that every propose explores)."""
    alpha, s.alpha = s.alpha, 1e9
    for r in rewards:
        s.ask()
        assert s.last_mode == "explore"
        s.tell(r)
    s.alpha = alpha


CENTROIDS = np.array([[0.4, 0.0, 0.7], [0.5, 0.1, 0.75], [0.55, -0.05, 0.65], [0.45, 0.05, 0.72]])


def test_p_explore_formula():
    assert explore_probability(0.05, 0.0) == 1.0  # nothing varied yet: explore
    assert explore_probability(0.05, 0.1) == pytest.approx(0.5)
    assert explore_probability(0.05, 0.01) == 1.0  # clipped
    assert explore_probability(0.0, 0.2) == 0.0
    s = search(CENTROIDS, alpha=0.005)
    assert s.p_explore() == 1.0
    explore(s, [R0 - 0.01, R0])  # sigma_max = 0.01 / |R0| = 0.1
    assert s.p_explore() == pytest.approx(0.005 / 0.1)


def test_exploit_weights_formula():
    w = exploit_weights(10.0, np.array([0.0, -0.5, 1.0]))  # sign does not matter: |R_i - R_0|
    z = np.exp([0.0, 5.0, 10.0])
    assert np.allclose(w, z / z.sum())
    assert np.allclose(exploit_weights(10.0, np.zeros(4)), 0.25)


def test_explore_moves_a_centroid_to_visited_with_its_reward():
    sampler = FirstSampler()
    s = search(CENTROIDS, sampler=sampler)
    x = s.ask()
    assert np.array_equal(x, CENTROIDS[0])
    unvisited, visited = sampler.calls[0]
    assert np.array_equal(unvisited, CENTROIDS) and np.array_equal(visited, [ORIGIN])
    s.tell(-0.12)
    assert np.array_equal(s.visited, [ORIGIN, CENTROIDS[0]])
    assert np.allclose(s.visited_rewards, [R0, -0.12])
    assert np.array_equal(s.unvisited, CENTROIDS[1:])


def test_a_first_point_is_proposed_before_any_draw_and_joins_the_visited_set():
    sampler = FirstSampler()
    s = search(CENTROIDS, sampler=sampler, first_m=np.array([0.45, 0.3, 0.7]))  # y outside B: clipped into it
    rng_state = s._rng.bit_generator.state
    x = s.ask()
    assert np.array_equal(x, [0.45, 0.2, 0.7]) and s.last_mode == "first"
    assert sampler.calls == [] and s._rng.bit_generator.state == rng_state  # no draw, no sampler call
    s.tell(-0.05)
    assert np.array_equal(s.visited, [ORIGIN, [0.45, 0.2, 0.7]]) and np.allclose(s.visited_rewards, [R0, -0.05])
    assert np.array_equal(s.unvisited, CENTROIDS)  # every centroid is still to be tried
    explore(s, [-0.1])
    assert np.array_equal(sampler.calls[0][1], [ORIGIN, [0.45, 0.2, 0.7]])  # the sampler sees both points


def test_several_first_points_are_proposed_in_order_before_the_sampler():
    sampler = FirstSampler()
    firsts = np.array([[0.45, 0.1, 0.7], [0.45, 0.115, 0.7], [0.45, 0.085, 0.7]])
    s = search(CENTROIDS, sampler=sampler, first_m=firsts)
    for k, point in enumerate(firsts):
        assert np.array_equal(s.ask(), point) and s.last_mode == "first"
        s.tell(-0.05 - k)
    assert sampler.calls == [] and np.array_equal(s.visited, [ORIGIN, *firsts])
    explore(s, [-0.1])
    assert np.array_equal(sampler.calls[0][1], [ORIGIN, *firsts])


def test_order_is_enforced():
    s = search(CENTROIDS)
    with pytest.raises(AskTellOrderError, match="without calling ask"):
        s.tell(0.0)
    s.ask()
    with pytest.raises(AskTellOrderError, match="twice"):
        s.ask()


def test_softmax_exploitation_prefers_high_variation_points():
    # variations |R_i - R_0| = [0, 0.02, 0.005, 0] over visited; alpha = 0 -> every propose exploits
    s = search(CENTROIDS, alpha=0.0, gamma=2.0, seed=7)
    explore(s, [R0 - 0.02, R0 + 0.005, R0])
    expected = exploit_weights(2.0, s.variation())
    counts = np.zeros(4, dtype=int)
    for _ in range(600):
        s.ask()
        assert s.last_mode == "exploit"
        counts[s.centre_index] += 1
        s.tell(-10.0)  # worse than every centre: the visited set stays as it is
    assert counts[1] > counts[2] > max(counts[0], counts[3])
    # the draws follow eq. 4 (chi-square at a fixed seed, alpha = 0.001)
    assert chisquare(counts, 600 * expected).pvalue > 0.001


def test_local_search_recentres_and_keeps_its_optimizer_while_the_centre_stays():
    factory = Factory()
    s = search(CENTROIDS, alpha=0.0, gamma=50.0, factory=factory)
    explore(s, [R0 - 0.03, R0])  # centroid 0 varied by 0.03, centroid 1 not
    x = s.ask()
    assert s.centre_index == 1 and np.array_equal(s.centre, CENTROIDS[0])
    bounds, x0, opt = factory.made[0]
    assert np.array_equal(x0, CENTROIDS[0])
    want = local_box(CENTROIDS[0], 0.05, BOX)
    assert np.array_equal(bounds.lower, want.lower) and np.array_equal(bounds.upper, want.upper)
    # the centre's known reward was told for x0 without a rollout; the proposal is the optimizer's next point
    assert len(opt.told) == 1 and np.array_equal(opt.told[0][0], CENTROIDS[0]) and opt.told[0][1] == R0 - 0.03
    assert np.allclose(x, CENTROIDS[0] + [0.01, 0, 0])
    s.tell(R0 - 0.02)  # beats the centre's R (-0.13): joins the visited set
    assert len(s.visited) == 4 and np.allclose(s.visited[-1], x)
    s.ask()
    assert len(factory.made) == 1 and s.centre_index == 1  # same centre drawn: same optimizer goes on
    s.tell(R0 + 0.05)  # beats -0.13 and varies most (0.05): the next draw recentres on it
    new_centre = s.visited[-1]
    s.ask()
    assert len(factory.made) == 2 and s.centre_index == 4
    bounds, x0, _ = factory.made[1]
    assert np.array_equal(x0, new_centre)
    assert np.allclose(bounds.lower, np.maximum(new_centre - 0.05, BOX.lower))


def test_variation_objective_tells_and_compares_the_variation():
    factory = Factory()
    s = search(CENTROIDS, alpha=0.0, gamma=50.0, factory=factory, objective="variation")
    explore(s, [R0 - 0.03])
    s.ask()
    opt = factory.made[0][2]
    assert opt.told[0][1] == pytest.approx(0.03)
    s.tell(R0 - 0.01)  # higher R but less variation: not a better candidate under this objective
    assert opt.told[1][1] == pytest.approx(0.01) and len(s.visited) == 2
    s.ask()
    s.tell(R0 - 0.06)
    assert len(s.visited) == 3 and s.visited_rewards[-1] == pytest.approx(R0 - 0.06)


def test_when_every_centroid_is_visited_the_search_exploits():
    s = search(CENTROIDS[:2], alpha=1.0)
    explore(s, [R0, R0])  # nothing varied: p_explore stays 1, but there is nothing left to explore
    assert s.p_explore() == 1.0
    s.ask()
    assert s.last_mode == "exploit"


def test_box_search_tells_x0_its_known_value_first():
    opt = ScriptedOptimizer(BOX, seed=0, x0=ORIGIN, steps=[np.array([0.05, 0, 0]), np.array([0.1, 0, 0])])
    s = BoxGraspSearch(optimizer=opt, origin_m=ORIGIN, origin_reward=R0)
    x = s.ask()
    assert len(opt.told) == 1 and np.array_equal(opt.told[0][0], ORIGIN) and opt.told[0][1] == R0
    assert np.allclose(x, ORIGIN + np.array([0.05, 0, 0]))
    s.tell(-0.2)
    assert np.allclose(opt.told[1][0], x) and opt.told[1][1] == -0.2
    assert np.allclose(s.ask(), ORIGIN + np.array([0.1, 0, 0]))


# task phase ---------------------------------------------------------------------------------------------------


def task_search(freeze_m=0.02):
    made = []

    def factory(bounds, x0):
        opt = ScriptedOptimizer(bounds, seed=0, x0=x0, steps=[np.array([0.0, 0.01 * (i + 1), 0]) for i in range(20)])
        made.append(opt)
        return opt

    x0 = np.array([[0.4, 0.0, 0.9], [0.5, 0.2, 0.7]])
    boxes = [Box(lower=p - 0.3, upper=p + 0.3) for p in x0]
    return TaskSearch(x0_m=x0, boxes=boxes, make_optimizer=factory, freeze_m=freeze_m), made, x0


def test_task_rows_freeze_thaw_and_solve_in_one_rollout():
    t, made, x0 = task_search()
    p1 = t.ask()
    assert np.array_equal(p1, x0)  # the prior's waypoints first
    t.tell(np.array([-1.0, -5.0]), np.array([0.01, 0.05]))  # row 0 under freeze_m: frozen
    assert t.frozen.tolist() == [True, False] and not t.solved
    p2 = t.ask()
    assert np.array_equal(p2[0], p1[0])  # the frozen row keeps its point ...
    assert len(made[0].told) == 1  # ... and its optimizer is not asked again
    assert np.allclose(p2[1], x0[1] + [0, 0.01, 0]) and made[1].told[-1][1] == -5.0
    t.tell(np.array([-3.0, -4.0]), np.array([0.03, 0.04]))  # row 0 rose again: it thaws
    assert t.frozen.tolist() == [False, False] and not t.solved
    p3 = t.ask()
    assert np.allclose(p3[0], x0[0] + [0, 0.01, 0]) and np.allclose(p3[1], x0[1] + [0, 0.02, 0])
    t.tell(np.array([-1.0, -1.0]), np.array([0.015, 0.01]))
    assert t.solved and t.frozen.all()


def test_task_search_is_solved_by_the_last_row():
    # the last row is where the object ends: an earlier row still off does not keep the task from being done
    t, _, _ = task_search()
    t.ask()
    t.tell(np.array([-1.0, -5.0]), np.array([0.01, 0.05]))  # an earlier row under freeze_m is not enough
    assert not t.solved
    t.ask()
    t.tell(np.array([-3.0, -1.0]), np.array([0.03, 0.01]))
    assert t.solved and t.frozen.tolist() == [False, True]


def test_task_search_order_is_enforced():
    t, _, _ = task_search()
    with pytest.raises(AskTellOrderError, match="without calling ask"):
        t.tell(np.zeros(2), np.zeros(2))
    t.ask()
    with pytest.raises(AskTellOrderError, match="twice"):
        t.ask()


def test_prefeed_learns_from_the_grasp_rollout():
    t, made, x0 = task_search()
    # the grasp-success rollout visited row 0 (at the prior's point) but not row 1
    t.prefeed(np.array([True, False]), np.array([x0[0], [0, 0, 0]]), np.array([-0.5, 0.0]), np.array([0.01, np.inf]))
    assert made[0].told[0][1] == -0.5 and not made[1].told
    assert t.frozen.tolist() == [True, False] and not t.solved
    p = t.ask()
    assert np.array_equal(p, x0)  # row 0 frozen at the prior's point, row 1 asks its x0
    t2, _, x0 = task_search()
    t2.prefeed(np.array([True, True]), x0, np.array([-0.1, -0.1]), np.array([0.01, 0.015]))
    assert t2.solved  # the grasp rollout already showed the last row under freeze_m
    t3, _, x0 = task_search()
    t3.prefeed(np.array([True, True]), x0, np.array([-0.1, -0.1]), np.array([0.05, 0.015]))
    assert t3.solved and t3.frozen.tolist() == [False, True]
    t4, _, x0 = task_search()
    off = x0 + [0.0, 0.05, 0.0]  # the last row visited elsewhere than its optimizer's first point: not told, unsolved
    t4.prefeed(np.array([True, True]), np.array([x0[0], off[1]]), np.array([-0.1, -0.1]), np.array([0.01, 0.01]))
    assert not t4.solved
