from dataclasses import replace

import numpy as np
import pytest
from explore_fakes import WORKSPACE, FakeWorld, RecordingRegistry, ScriptedOptimizer, raised_at_the_end, run
from viewil_explore.grasp import CVTGraspSearch
from viewil_explore.optimizers import BayesianOptimizer
from viewil_explore.params import VIEWIL_DEPARTURES
from viewil_explore.regions import grasp_box, task_box
from viewil_explore.samplers import UniformSampler, ViewSampler
from viewil_explore.split import SplitExplorer
from viewil_explore.view import SplitBOExplorer, ViewExplorer, ViewilExplorer

from view_core.errors import AskTellOrderError, ConfigError
from view_core.interfaces import ExplorationProblem
from view_core.model import Box, Feedback, ObjectTrack, Plan, Prior, Subtask, Trajectory
from view_core.registry import Registry

CUP = np.array([0.45, 0.05, 0.675])
GOAL = np.array([0.45, 0.25, 0.675])
FAST = {"n_regions": 30, "n_samples": 1500}  # a coarser CVT keeps these mechanics tests quick


def setup(task="move", noise=0.1, seed=0, object_noise=0.01):
    world = FakeWorld(task=task, cup_m=CUP, goal_m=GOAL)
    problem = world.problem(noise_m=noise, object_noise_m=object_noise, rng=np.random.default_rng(seed))
    return world, problem


def view(problem, registry=None, seed=0, **params):
    reg = registry or Registry()
    return reg.create("explorers", "view", problem, registry=reg, seed=seed, **{**FAST, **params})


def test_first_ask_is_the_whole_prior_replay_and_the_first_visited_grasp():
    world, problem = setup()
    ex = view(problem)
    assert isinstance(ex, ViewExplorer) and ex.phase == "grasp" and not ex.done
    plan = ex.ask()
    prior = problem.subtask.prior.hand
    assert np.array_equal(plan.positions_m, WORKSPACE.clip(prior.positions_m))
    assert np.array_equal(plan.index, np.arange(4)) and np.array_equal(plan.gripper, prior.gripper)
    fb = world.feedback(plan)
    assert not fb.holding[2]  # this prior misses the cup
    ex.tell(fb)
    assert ex.rollouts == 1 and ex.phase == "grasp"
    s = ex.grasp_search
    assert np.array_equal(s.visited, [plan.positions_m[1]])
    assert s.visited_rewards.tolist() == [fb.rewards[2]]  # R_0 = the reward at row g+1
    assert len(s.unvisited) == FAST["n_regions"] and np.all(ex.box.contains(ex.centroids))


def test_ask_tell_order_and_plan_identity_are_enforced():
    world, problem = setup()
    ex = view(problem)
    with pytest.raises(AskTellOrderError, match=r"tell\(\) was called without calling ask\(\)"):
        ex.tell(world.feedback(ex.__class__(problem, registry=Registry(), seed=0, **FAST).ask()))
    plan = ex.ask()
    with pytest.raises(AskTellOrderError, match=r"ask\(\) was called twice"):
        ex.ask()
    other = Plan(positions_m=plan.positions_m + 0.01, gripper=plan.gripper, index=plan.index)
    with pytest.raises(AskTellOrderError, match="plan other than"):
        ex.tell(world.feedback(other))
    ex.tell(world.feedback(plan))  # the pending plan is still accepted


def test_grasp_plans_replace_only_the_grasp_row():
    world, problem = setup()
    ex = view(problem)
    prior = WORKSPACE.clip(problem.subtask.prior.hand.positions_m)
    ex.tell(world.feedback(ex.ask()))
    for _ in range(6):
        assert ex.phase == "grasp"
        plan = ex.ask()
        assert np.array_equal(plan.index, [0, 1, 2]) and np.array_equal(plan.gripper, [0.0, 1.0, 1.0])
        assert np.array_equal(plan.positions_m[[0, 2]], prior[[0, 2]])
        assert ex.box.contains(plan.positions_m[1])
        fb = world.feedback(plan)
        ex.tell(fb)
        if fb.holding[2]:
            break


def test_grasp_success_starts_the_task_phase_with_the_grasp_fixed():
    world, problem = setup()
    ex = view(problem)
    out = run(ex, world, budget=100)
    assert out["done"], "the fake world is solvable at this noise"
    held = out["plans"][out["grasp_at"] - 1]
    assert np.array_equal(ex.grasp_point, held.positions_m[1])
    task_plans = out["plans"][out["grasp_at"] :]
    prior = WORKSPACE.clip(problem.subtask.prior.hand.positions_m)
    for plan in task_plans:
        assert len(plan) == 4 and np.array_equal(plan.positions_m[0], prior[0])
        assert np.array_equal(plan.positions_m[1], ex.grasp_point)
    # the last rollout is a real full-plan success: held, the last row (where the object ends) under freeze_m, and
    # it is the solution
    fb = world.feedback(ex.solution)
    assert ex.solution is out["plans"][-1] and fb.holding[2] and fb.object_error_m[-1] < ex.params.freeze_m
    assert ex.phase == "task"
    with pytest.raises(AskTellOrderError, match="solved"):
        ex.ask()


def test_a_prior_that_works_is_done_after_its_replay():
    world, problem = setup(noise=0.0, object_noise=0.0)
    ex = view(problem)
    out = run(ex, world)
    assert out["asks"] == 1 and ex.done and np.array_equal(ex.solution.positions_m, out["plans"][0].positions_m)


def scripted_registry(grasp_step):
    """ours-bo whose grasp optimizer jumps from the prior's grasp point straight to ``x0 + grasp_step``."""

    class Jump(ScriptedOptimizer):
        def __init__(self, bounds, *, seed, x0=None):
            super().__init__(bounds, seed=seed, x0=x0, steps=[grasp_step])

    return RecordingRegistry({("optimizers", "jump"): Jump})


@pytest.mark.parametrize("task", ["pick", "move"])
def test_no_confirmation_rollouts_after_the_grasp(task):
    # an exact prior except for the grasp row: once the grasp holds, pick (whose grasp plan covers every row) is
    # done in that very rollout; move freezes its lift row from it and needs one full plan for the place row
    world = FakeWorld(task=task, cup_m=CUP, goal_m=GOAL)
    problem = world.problem(noise_m=0.0, object_noise_m=0.0, rng=np.random.default_rng(0))
    hand = problem.subtask.prior.hand
    pos = hand.positions_m.copy()
    pos[1] += [0.0, 0.06, 0.0]  # the prior grasps 6 cm beside the cup
    problem = type(problem)(
        subtask=type(problem.subtask)(prior=problem.subtask.prior.with_hand_positions(pos), grasp_index=1),
        workspace=WORKSPACE,
        reward_unit="m",
    )
    reg = scripted_registry(np.array([0.0, -0.06, 0.0]))
    ex = reg.create("explorers", "ours-bo", problem, registry=reg, seed=0, grasp_optimizer="jump")
    out = run(ex, world)
    assert out["grasp_at"] == 2 and ex.done
    assert out["asks"] == (2 if task == "pick" else 3)
    if task == "move":
        assert out["plans"][-1].positions_m[2].tolist() == WORKSPACE.clip(pos)[2].tolist()  # lift row kept


def test_components_are_created_by_name_through_the_registry():
    world, problem = setup()

    class Probe(ScriptedOptimizer):
        pass

    reg = RecordingRegistry({("optimizers", "probe"): Probe})
    ex = view(problem, registry=reg, sampler="uniform", local_optimizer="probe", task_optimizer="probe")
    assert isinstance(ex.sampler, UniformSampler)
    run(ex, world, budget=60)
    names = {(c[0], c[1]) for c in reg.created}
    assert ("samplers", "uniform") in names and ("optimizers", "probe") in names
    assert ("optimizers", "bo") not in names
    for _family, _name, args, kwargs, _obj in reg.made("optimizers"):
        assert set(kwargs) >= {"seed", "x0"} and args[0].contains(kwargs["x0"])
    # the defaults are "view" and "bo", with the task default kappa 1.0 (see SplitExplorer)
    reg2 = RecordingRegistry()
    ex2 = view(problem, registry=reg2)
    assert isinstance(ex2.sampler, ViewSampler)
    run(ex2, world, budget=30)
    bos = [c for c in reg2.made("optimizers", "bo")]
    assert bos and all(isinstance(c[4], BayesianOptimizer) for c in bos)


def test_same_seed_gives_the_same_plans():
    world, problem = setup()
    # without the object-first probe, so that the seeded search (not the probe) makes the plans
    a = run(view(problem, seed=3, object_first=False), world, budget=25)["plans"]
    b = run(view(problem, seed=3, object_first=False), world, budget=25)["plans"]
    c = run(view(problem, seed=4, object_first=False), world, budget=25)["plans"]
    assert len(a) == len(b) and all(np.array_equal(p.positions_m, q.positions_m) for p, q in zip(a, b, strict=True))
    assert any(not np.array_equal(p.positions_m, q.positions_m) for p, q in zip(a, c, strict=False))


def test_bad_parameters_are_reported():
    _, problem = setup()
    with pytest.raises(ConfigError, match="epsilon_m"):
        ViewExplorer(problem, registry=Registry(), seed=0, epsilon_m=0.0)
    with pytest.raises(ConfigError, match="local_objective"):
        ViewExplorer(problem, registry=Registry(), seed=0, local_objective="best")
    for flag in ("object_first", "direct_approach", "correct_start"):
        with pytest.raises(ConfigError, match=rf"ViewExplorer\.{flag}: Input should be a valid boolean, got 'false'"):
            ViewExplorer(problem, registry=Registry(), seed=0, **{flag: "false"})
    with pytest.raises(ConfigError, match="explorer 'view'.bogus: unknown parameter; .* accepts delta_m"):
        Registry().create("explorers", "view", problem, registry=Registry(), seed=0, bogus=1)
    with pytest.raises(ConfigError, match=r"sampler: unknown sampler 'nosuch'"):
        Registry().create("explorers", "view", problem, registry=Registry(), seed=0, sampler="nosuch")
    with pytest.raises(ConfigError, match=r"local_optimizer: .*kappa: Input should be greater than or equal to 0"):
        Registry().validate("explorers", "view", {"local_optimizer_params": {"kappa": -1.0}})
    assert isinstance(Registry().create("explorers", "ours-bo", problem, registry=Registry(), seed=0), SplitBOExplorer)


def test_split_explorers_share_their_split_parameters():
    shared = SplitExplorer.Params.model_fields
    assert {"object_first", "direct_approach", "correct_start", "regrasp_after", "freeze_m"} <= set(shared)
    for cls in (ViewExplorer, SplitBOExplorer):
        assert issubclass(cls.Params, SplitExplorer.Params)  # declared once, inherited
        for name, info in shared.items():
            assert cls.Params.model_fields[name].default == info.default, (cls.__name__, name)


@pytest.mark.parametrize("objective", ["error", "reward"])
def test_task_optimizers_learn_the_chosen_objective(objective):
    # rewards in "pixels" (450 per metre) so that reward and minus error differ
    world = FakeWorld(task="move", cup_m=CUP, goal_m=GOAL, px_per_m=450.0)
    problem = world.problem(noise_m=0.05, object_noise_m=0.01, rng=np.random.default_rng(1))
    reg = RecordingRegistry({("optimizers", "probe"): ScriptedOptimizer})
    ex = view(problem, registry=reg, task_optimizer="probe", task_objective=objective, correct_start=False)
    out = run(ex, world, budget=40)
    assert out["grasp_at"] is not None
    task_opts = reg.made("optimizers", "probe")[-2:]  # the two task rows' optimizers are made last
    assert [np.array_equal(c[3]["x0"], ex._prior[r]) for c, r in zip(task_opts, (2, 3), strict=True)] == [True] * 2
    checked = 0
    for row, (*_, opt) in zip((2, 3), task_opts, strict=True):
        for x, value in opt.told:
            # the value told for x is that row's reward or minus its error, in a rollout since the grasp held that
            # visited x there (the grasp-success rollout itself, for the lift row it covered)
            since = out["plans"][out["grasp_at"] - 1 :]
            fbs = [world.feedback(p) for p in since if len(p) > row and np.allclose(p.positions_m[row], x)]
            wants = [fb.rewards[row] if objective == "reward" else -fb.object_error_m[row] for fb in fbs]
            assert any(value == pytest.approx(w) for w in wants)
            checked += 1
    assert checked >= 2
    with pytest.raises(ConfigError, match="task_objective"):
        view(problem, task_objective="pixels")


def test_a_grasp_that_keeps_dropping_the_object_is_rejected():
    # a scripted sequence of feedback: the prior's grasp holds once, then the task rollouts never hold at row g+1
    world = FakeWorld(task="pick", cup_m=CUP, goal_m=CUP + [0, 0, 0.15])
    problem = world.problem(noise_m=0.0, object_noise_m=0.0, rng=np.random.default_rng(0))
    ex = ViewExplorer(problem, registry=Registry(), seed=0, regrasp_after=2, freeze_m=1e-6)
    g = problem.subtask.grasp_index

    def feedback(plan, held):
        fb = world.feedback(plan)
        holding = np.zeros(len(plan), bool)
        holding[g + 1 :] = held
        return Feedback(
            plan=fb.plan,
            rewards=fb.rewards,
            object_error_m=fb.object_error_m + 0.1,
            holding=holding,
            object_lost=False,
            rollout=fb.rollout,
        )

    ex.tell(feedback(ex.ask(), True))  # the prior replay holds: grasp solved, task phase starts
    assert ex.phase == "task" and ex.grasp_point is not None
    ex.tell(feedback(ex.ask(), False))
    assert ex.phase == "task"  # one drop is only a low reward
    ex.tell(feedback(ex.ask(), False))
    assert ex.phase == "grasp" and ex.grasp_point is None and ex.regrasps == 1
    plan = ex.ask()
    assert len(plan) == g + 2  # grasp-phase plans again: rows 0..g+1
    with pytest.raises(ConfigError, match="regrasp_after"):
        ViewExplorer(problem, registry=Registry(), seed=0, regrasp_after=-1)


def test_a_grasp_that_keeps_setting_the_object_down_on_its_side_is_rejected_with_regrasp_on_tip():
    # the task rollouts hold the object, but each ends with it lower than it started (a cup on its side)
    world = FakeWorld(task="move", cup_m=CUP, goal_m=GOAL)
    problem = world.problem(noise_m=0.0, object_noise_m=0.0, rng=np.random.default_rng(0))
    g = problem.subtask.grasp_index

    def tipped(plan, drop_m):
        fb = world.feedback(plan)
        r = fb.rollout
        low = replace(r, object_final_m=r.object_final_m - [0.0, 0.0, drop_m])
        return replace(fb, object_error_m=fb.object_error_m + 0.1, rollout=low)

    for tip_m, drop_m, rejected in ((0.015, 0.025, True), (0.015, 0.01, False), (0.0, 0.025, False)):
        ex = ViewExplorer(problem, registry=Registry(), seed=0, regrasp_after=3, regrasp_on_tip_m=tip_m, freeze_m=1e-6)
        fb = world.feedback(ex.ask())
        assert fb.holding[g + 1]
        ex.tell(replace(fb, object_error_m=fb.object_error_m + 0.1))  # the prior replay holds: task phase
        for _ in range(3):
            assert ex.phase == "task"
            ex.tell(tipped(ex.ask(), drop_m))
        assert (ex.phase == "grasp" and ex.regrasps == 1) is rejected, (tip_m, drop_m)
    # a drop and a tip in a row count together; an upright rollout in between resets the count
    ex = ViewExplorer(problem, registry=Registry(), seed=0, regrasp_after=2, regrasp_on_tip_m=0.015, freeze_m=1e-6)
    fb = world.feedback(ex.ask())
    ex.tell(replace(fb, object_error_m=fb.object_error_m + 0.1))
    ex.tell(tipped(ex.ask(), 0.025))
    ex.tell(tipped(ex.ask(), 0.0))
    assert ex.phase == "task"
    ex.tell(tipped(ex.ask(), 0.025))
    plan = ex.ask()
    fb = world.feedback(plan)
    ex.tell(replace(fb, holding=np.zeros(len(plan), bool), object_error_m=fb.object_error_m + 0.1))
    assert ex.phase == "grasp" and ex.regrasps == 1
    with pytest.raises(ConfigError, match="regrasp_on_tip_m"):
        ViewExplorer(problem, registry=Registry(), seed=0, regrasp_on_tip_m=-0.01)


def test_task_rows_start_where_the_held_object_missed_undone():
    # pick: the grasp-success rollout carried the object to the noisy lift point; the lift row's optimizer must
    # start at prior - (object - demonstrated object), which in this rigid fake world lands on the demonstration
    # (correct_start is one of viewil's departures, off in the paper's view: switched on here)
    world = FakeWorld(task="pick", cup_m=CUP, goal_m=CUP + [0, 0, 0.15])
    problem = world.problem(noise_m=0.08, object_noise_m=0.0, rng=np.random.default_rng(3))
    reg = RecordingRegistry({("optimizers", "probe"): ScriptedOptimizer})
    ex = view(problem, registry=reg, task_optimizer="probe", correct_start=True)
    out = run(ex, world, budget=60)
    assert out["grasp_at"] is not None
    g = problem.subtask.grasp_index
    grasp_plan = out["plans"][out["grasp_at"] - 1]
    fb = world.feedback(grasp_plan)
    miss = fb.rollout.object_positions_m[g + 1] - problem.subtask.prior.obj.positions_m[g + 1]
    (*_, kwargs, _opt) = reg.made("optimizers", "probe")[-1]
    want = ex.task_search.boxes[0].clip(ex._prior[g + 1] - miss)
    assert np.linalg.norm(miss) > ex.params.freeze_m  # the prior's lift point really missed
    assert np.allclose(kwargs["x0"], want)
    first_task = world.feedback(out["plans"][out["grasp_at"]])
    assert first_task.object_error_m[g + 1] < np.linalg.norm(miss)


def test_task_rows_start_where_the_held_object_lands_on_the_demonstration():
    world, problem = setup(task="move", noise=0.1, seed=2, object_noise=0.0)
    reg = RecordingRegistry({("optimizers", "probe"): ScriptedOptimizer})
    ex = view(problem, registry=reg, task_optimizer="probe", correct_start=True)  # viewil's departure, switched on
    g = problem.subtask.grasp_index
    grasp_fb = None
    while ex.phase == "grasp":
        fb = world.feedback(ex.ask())
        ex.tell(fb)
        grasp_fb = fb
    assert grasp_fb is not None and grasp_fb.holding[g + 1] and len(grasp_fb.plan) == g + 2
    # the object's place in the hand, seen at row g+1 of the grasp-success rollout, carried to every task row
    offset = grasp_fb.rollout.object_positions_m[g + 1] - grasp_fb.rollout.ee_positions_m[g + 1]
    demo = problem.subtask.prior.obj.positions_m
    task_opts = reg.made("optimizers", "probe")[-2:]
    for row, (_, _, (bounds,), kwargs, _) in zip((g + 1, g + 2), task_opts, strict=True):
        want = problem.workspace.clip(demo[row] - offset)
        assert np.allclose(kwargs["x0"], want), row
        assert not np.allclose(kwargs["x0"], ex._prior[row], atol=0.02)  # not the prior's point (0.1 m noise)
        box = task_box(
            want,
            demo[row],
            delta_m=ex.params.task_delta_m,
            object_margin_m=ex.params.task_object_margin_m,
            workspace=problem.workspace,
        )
        assert np.allclose(bounds.lower, box.lower) and np.allclose(bounds.upper, box.upper)
    # the fake world carries the object rigidly, so that start solves the task in the next rollout
    plan = ex.ask()
    ex.tell(world.feedback(plan))
    assert ex.done and np.all(world.feedback(ex.solution).object_error_m[g + 1 :] < ex.params.freeze_m)


def _move_with_a_retreat_row(seed=2):
    """A move whose prior ends with the hand's retreat after the release (the demonstrated cup stays put)."""
    world, problem = setup(task="move", noise=0.1, seed=seed, object_noise=0.0)
    hand = problem.subtask.prior.hand
    t = np.arange(5, dtype=float)
    world.obj_track_m = np.vstack([world.obj_track_m, world.obj_track_m[-1]])
    prior = Prior(
        hand=Trajectory(
            times_s=t,
            positions_m=np.vstack([hand.positions_m, hand.positions_m[-1] + [0.0, 0.0, 0.1]]),
            contact=np.r_[hand.contact, False],
            gripper=np.r_[hand.gripper, 0.0],
        ),
        obj=ObjectTrack(tag="cup", times_s=t, positions_m=world.obj_track_m),
    )
    return world, ExplorationProblem(subtask=Subtask(prior=prior, grasp_index=1), workspace=WORKSPACE, reward_unit="m")


def test_rows_after_the_release_keep_the_priors_motion_away_from_it():
    # a move whose prior ends with the hand's retreat after the release. With correct_start the release row starts at
    # "demo point - held offset"; the retreat row keeps the prior's motion away from the release row. The held offset
    # would send it to the same point (the object rests there), the open hand back down onto the cup.
    world, problem = _move_with_a_retreat_row()
    reg = RecordingRegistry({("optimizers", "probe"): ScriptedOptimizer})
    ex = view(problem, registry=reg, task_optimizer="probe", correct_start=True)
    while ex.phase == "grasp":
        ex.tell(world.feedback(ex.ask()))
    starts = [kwargs["x0"] for (*_, kwargs, _opt) in reg.made("optimizers", "probe")[-3:]]  # rows 2, 3, 4
    place, retreat = starts[1], starts[2]
    assert not np.allclose(place, ex._prior[3], atol=0.02)  # the release row was corrected (0.1 m prior noise)
    assert np.allclose(retreat, WORKSPACE.clip(place + ex._prior[4] - ex._prior[3]))
    assert retreat[2] > place[2] + 0.05  # up and away, not back down onto the cup


@pytest.mark.parametrize("end_at_release", [False, True])
def test_with_end_at_release_every_plan_stops_at_the_release(end_at_release):
    # rows 0-4: start, grasp, carry, release (the gripper's first 0 after the grasp), retreat
    world, problem = _move_with_a_retreat_row()
    assert problem.subtask.prior.hand.gripper.tolist() == [0.0, 1.0, 1.0, 0.0, 0.0]
    ex = view(problem, correct_start=True, end_at_release=end_at_release)
    rows = np.arange(4 if end_at_release else 5)
    result = run(ex, world, budget=60)
    plans = result["plans"]
    assert np.array_equal(plans[0].index, rows)  # rollout 1 replays the prior, up to the release
    assert all(len(p) == 3 for p in plans if p.index[-1] == 2)  # grasp-phase plans end at row g+1 as before
    assert all(np.array_equal(p.index, rows) for p in plans if len(p) > 3)
    assert ex.done and np.array_equal(ex.solution.index, rows)
    assert np.array_equal(ex.solution.gripper, problem.subtask.prior.hand.gripper[rows])


def test_end_at_release_keeps_every_row_of_a_prior_that_never_opens():
    _, problem = setup(task="pick", noise=0.05, seed=1, object_noise=0.0)
    n = len(problem.subtask.prior)
    ex = view(problem, end_at_release=True)
    assert np.array_equal(ex.ask().index, np.arange(n))


@pytest.mark.parametrize("rest_m", [0.0, 0.015])
def test_with_rest_m_a_resting_row_passes_only_within_rest_m_of_the_demonstrations_height(rest_m):
    # an exact move prior: its replay holds and places. Told that the cup ended 2 cm above the demonstration's (3-D
    # error 2.04 cm, under freeze_m), the search is solved unless rest_m asks the resting cup for 1.5 cm in height
    world, problem = setup(task="move", noise=0.0, seed=0, object_noise=0.0)
    ex = view(problem, rest_m=rest_m)
    ex.tell(raised_at_the_end(world, ex.ask(), 0.02))
    assert ex.done is (rest_m == 0.0)
    if rest_m:
        # the lift row (the demonstrated cup 15 cm up, not resting) froze on its 3-D error alone
        assert ex.task_search.frozen[0] and not ex.task_search.frozen[-1]
        ex.tell(raised_at_the_end(world, ex.ask(), 0.012))
        assert ex.done


def test_without_correct_start_task_rows_start_at_the_prior():
    world, problem = setup(task="move", noise=0.1, seed=2, object_noise=0.0)
    reg = RecordingRegistry({("optimizers", "probe"): ScriptedOptimizer})
    ex = view(problem, registry=reg, task_optimizer="probe", correct_start=False)
    while ex.phase == "grasp":
        ex.tell(world.feedback(ex.ask()))
    g = problem.subtask.grasp_index
    demo = problem.subtask.prior.obj.positions_m
    p = ex.params
    for row, (_, _, (bounds,), kwargs, _) in zip((g + 1, g + 2), reg.made("optimizers", "probe")[-2:], strict=True):
        assert np.array_equal(kwargs["x0"], ex._prior[row])
        box = task_box(
            ex._prior[row],
            demo[row],
            delta_m=p.task_delta_m,
            object_margin_m=p.task_object_margin_m,
            workspace=problem.workspace,
        )
        assert np.allclose(bounds.lower, box.lower) and np.allclose(bounds.upper, box.upper)


def test_task_boxes_reach_the_demonstrated_object_a_noisy_prior_row_misses():
    # a box of task_delta_m around the prior's row can miss where the held object must go; each task row's box also
    # covers the demonstration's object there +- task_object_margin_m, while the search still starts at the prior
    world, problem = setup(task="move", noise=0.1, seed=2, object_noise=0.0)
    reg = RecordingRegistry({("optimizers", "probe"): ScriptedOptimizer})
    ex = view(problem, registry=reg, task_optimizer="probe", task_delta_m=0.02)
    while ex.phase == "grasp":
        ex.tell(world.feedback(ex.ask()))
    g = problem.subtask.grasp_index
    demo = problem.subtask.prior.obj.positions_m
    margin = ex.params.task_object_margin_m
    missed = 0
    for row, (_, _, (bounds,), kwargs, _) in zip((g + 1, g + 2), reg.made("optimizers", "probe")[-2:], strict=True):
        assert np.array_equal(kwargs["x0"], ex._prior[row])
        cube = problem.workspace.intersect(Box(lower=ex._prior[row] - 0.02, upper=ex._prior[row] + 0.02))
        missed += not cube.contains(demo[row])
        reach = problem.workspace.intersect(Box(lower=demo[row] - margin, upper=demo[row] + margin))
        assert np.all(bounds.lower <= reach.lower + 1e-12) and np.all(bounds.upper >= reach.upper - 1e-12)
        assert np.all(bounds.lower <= cube.lower + 1e-12) and np.all(bounds.upper >= cube.upper - 1e-12)
    assert missed == 2  # 0.1 m of prior noise: neither row's own cube held the demonstrated object


def test_the_cvt_is_computed_only_when_the_search_first_explores():
    world, problem = setup(task="pick", noise=0.1, seed=0)
    # the paper's defaults: nothing to exploit after the prior replay (p_explore 1), so the first grasp ask explores
    ex = view(problem)
    ex.tell(world.feedback(ex.ask()))  # the prior replay
    assert ex.grasp_search is not None and "centroids" not in vars(ex)
    ex.ask()
    assert ex.grasp_search.last_mode == "explore" and "centroids" in vars(ex)
    # a prior that works needs no grasp search, and never computes the regions
    world0, problem0 = setup(task="pick", noise=0.0, object_noise=0.0)
    ex0 = view(problem0)
    assert run(ex0, world0)["asks"] == 1 and ex0.done and "centroids" not in vars(ex0)
    # with viewil's object-first probe the probe comes first: no region needed until the search explores
    ex = view(problem, object_first=True)
    ex.tell(world.feedback(ex.ask()))  # the prior replay
    plan = ex.ask()  # the object-first probe: no region needed yet
    assert "centroids" not in vars(ex) and np.allclose(plan.positions_m[1], ex.first_probe)
    fb = world.feedback(plan)
    missed = Feedback(
        plan=fb.plan,
        rewards=fb.rewards,
        object_error_m=fb.object_error_m,
        holding=np.zeros(len(plan), bool),
        object_lost=False,
        rollout=fb.rollout,
    )
    ex.tell(missed)
    ex.grasp_search.alpha = 1e9  # explore next
    ex.ask()
    assert "centroids" in vars(ex) and ex.grasp_search.last_mode == "explore"
    # the same regions as an eager computation with the same seed
    again = view(problem)
    assert np.array_equal(again.centroids, ex.centroids)


def test_approach_rows_before_the_grasp_are_held_at_the_start_with_direct_approach():
    _, problem = setup(task="pick", noise=0.1, seed=0)
    g = problem.subtask.grasp_index
    # give the prior an approach point between the start and the grasp (as SQUISH-E keeps under the tanh field)
    hand = problem.subtask.prior.hand
    pos = np.insert(hand.positions_m, g, hand.positions_m[g] + [0.01, 0.02, 0.015], axis=0)
    assert pos.shape[0] == len(hand) + 1
    traj = Trajectory(
        times_s=np.insert(hand.times_s, g, hand.times_s[g] - 1e-3),
        positions_m=pos,
        contact=np.insert(hand.contact, g, False),
        gripper=np.insert(hand.gripper, g, 0.0),
    )
    obj = problem.subtask.prior.obj
    track = replace(obj, times_s=traj.times_s, positions_m=np.insert(obj.positions_m, g, obj.positions_m[g], axis=0))
    pixels = None if obj.pixels is None else np.insert(obj.pixels, g, obj.pixels[g], axis=0)
    track = replace(track, pixels=pixels)
    sub = replace(problem.subtask, prior=replace(problem.subtask.prior, hand=traj, obj=track), grasp_index=g + 1)
    prob = ExplorationProblem(subtask=sub, workspace=problem.workspace, reward_unit=problem.reward_unit)
    # direct_approach is one of viewil's departures, off in the paper's view: switched on here
    direct = view(prob, direct_approach=True).ask()
    assert np.allclose(direct.positions_m[g], direct.positions_m[0])  # the approach row sits at the start
    assert np.allclose(direct.positions_m[g + 1], prob.workspace.clip(pos[g + 1]))  # the grasp is the prior's
    kept = view(prob).ask()  # the default keeps the approach row as extracted
    assert np.allclose(kept.positions_m[g], prob.workspace.clip(pos[g]))


def approach_world(noise=0.1, seed=0):
    """The pick fake world with an approach point 8 cm above the cup between the start and the grasp (row 1)."""
    world = FakeWorld(task="pick", cup_m=CUP, goal_m=CUP + [0, 0, 0.15])
    world.true_m = np.insert(world.true_m, 1, CUP + [0.0, 0.0, 0.08], axis=0)
    world.gripper = np.array([0.0, 0.0, 1.0, 1.0])
    world.grasp_index = 2
    world.demo_obj_m, _ = world.simulate(world.true_m, world.gripper)
    return world, world.problem(noise_m=noise, object_noise_m=0.01, rng=np.random.default_rng(seed))


def test_view_rolls_out_the_papers_grasp_plans_and_viewil_departs_from_them():
    world, problem = approach_world()
    sub, g = problem.subtask, problem.subtask.grasp_index
    assert g == 2
    prior = WORKSPACE.clip(sub.prior.hand.positions_m)

    def box_b(margin_m):
        return grasp_box(
            sub.prior.hand.positions_m[g],
            sub.object_grasp_m,
            delta_m=0.05,
            object_margin_m=margin_m,
            workspace=WORKSPACE,
        )

    reg = Registry()
    paper = reg.create("explorers", "view", problem, registry=reg, seed=0, **FAST)
    ours = reg.create("explorers", "viewil", problem, registry=reg, seed=0, **FAST)
    assert type(paper) is ViewExplorer and type(ours) is ViewilExplorer
    # B: the paper's is the hand-object diagonal alone; viewil's unites the 7 cm cube around the object estimate
    for ex, margin_m in ((paper, 0.0), (ours, VIEWIL_DEPARTURES["object_margin_m"])):
        want = box_b(margin_m)
        assert np.array_equal(ex.box.lower, want.lower) and np.array_equal(ex.box.upper, want.upper)
    assert np.all(ours.box.lower <= paper.box.lower) and np.all(ours.box.upper >= paper.box.upper)
    assert not np.array_equal(ours.box.lower, paper.box.lower) or not np.array_equal(ours.box.upper, paper.box.upper)
    # the approach row: replayed as extracted by view, held at the start by viewil, in every grasp-phase plan
    for ex, approach in ((paper, prior[1:g]), (ours, prior[[0]])):
        checked = 0
        while ex.phase == "grasp" and not ex.done and checked < 6:
            plan = ex.ask()
            assert np.array_equal(plan.positions_m[0], prior[0]) and np.allclose(plan.positions_m[1:g], approach)
            assert np.allclose(plan.gripper[: g + 1], [0.0, 0.0, 1.0])
            ex.tell(world.feedback(plan))
            checked += 1
        # view: the prior replay and at least one grasp-search plan; viewil's rollout 1 grasps at the object's
        # estimate (replay_grasp), which holds in this scene
        assert checked >= (2 if ex is paper else 1), type(ex).__name__
    assert not np.allclose(prior[1], prior[0])  # so the two explorers' approach rows really differ


R0 = -0.2  # the prior grasp's reward in the p_explore tests


def p_explore_after(rewards, *, reward_scale, alpha):
    """p_explore of a CVT search from R_0 = R0 once centroids with these rewards have been visited."""
    box = Box(lower=np.array([0.3, -0.1, 0.63]), upper=np.array([0.6, 0.2, 0.8]))
    s = CVTGraspSearch(
        box=box,
        centroids=np.random.default_rng(0).uniform(box.lower, box.upper, size=(len(rewards) + 1, 3)),
        origin_m=np.array([0.35, 0.15, 0.7]),
        origin_reward=R0,
        reward_scale=reward_scale,
        sampler=UniformSampler(seed=0),
        make_optimizer=lambda bounds, x0: ScriptedOptimizer(bounds, seed=0, x0=x0),
        rng=np.random.default_rng(0),
        alpha=alpha,
        gamma=10.0,
        epsilon_m=0.05,
    )
    for r in rewards:
        s.alpha = 1e9  # explore: visit the next centroid
        s.ask()
        assert s.last_mode == "explore"
        s.tell(r)
    s.alpha = alpha
    assert s.visited_rewards.tolist() == [R0, *rewards]
    return s.p_explore()


@pytest.mark.parametrize("alpha", [0.1, 0.005, 3.0])
def test_p_explore_is_the_papers_rule_with_sigma_normalised_by_its_max(alpha):
    # reward_scale=None: sigma_i = |R_i - R_0| / max_j |R_j - R_0|, so sigma_max is 0 or 1
    assert p_explore_after([], reward_scale=None, alpha=alpha) == 1.0  # nothing visited but R_0
    assert p_explore_after([R0, R0, R0], reward_scale=None, alpha=alpha) == 1.0  # no variation: nothing to exploit
    for d in (1e-9, -1e-3, 0.05, -5.0):  # any change, however small or large, makes sigma_max 1
        assert p_explore_after([R0, R0 + d], reward_scale=None, alpha=alpha) == min(alpha, 1.0), d


def test_p_explore_with_viewils_r0_scale_is_alpha_over_the_relative_variation():
    alpha = VIEWIL_DEPARTURES["alpha"]
    assert p_explore_after([R0, R0], reward_scale=abs(R0), alpha=alpha) == 1.0
    for rewards in ([R0 - 0.01, R0 + 0.05], [R0 + 1e-5], [R0, R0 - 0.002], [R0 + 0.4]):
        top = max(abs(r - R0) for r in rewards)
        want = float(np.clip(alpha * abs(R0) / top, 0.0, 1.0))
        assert p_explore_after(rewards, reward_scale=abs(R0), alpha=alpha) == pytest.approx(want), rewards
    # the cases above include both a clipped (1) and an unclipped p_explore
    assert p_explore_after([R0 + 1e-5], reward_scale=abs(R0), alpha=alpha) == 1.0
    assert p_explore_after([R0 + 0.4], reward_scale=abs(R0), alpha=alpha) == pytest.approx(0.0025)


def test_the_explorers_pass_their_variation_scale_to_the_grasp_search():
    # view: the paper's sigma (p_explore alpha once a reward changed); viewil: sigma over |R_0|
    world, problem = setup()
    for name in ("view", "viewil"):
        reg = Registry()
        ex = reg.create("explorers", name, problem, registry=reg, seed=0, object_first=False, **FAST)
        ex.tell(world.feedback(ex.ask()))
        varied = False
        while ex.phase == "grasp" and not varied and ex.rollouts < 40:
            ex.tell(world.feedback(ex.ask()))
            r = ex.grasp_search.visited_rewards
            top = float(np.max(np.abs(r - r[0])))
            varied = top > 0
        assert varied, name  # a visited point changed the reward, so the two rules differ
        p = ex.params
        want = p.alpha if name == "view" else float(np.clip(p.alpha * abs(r[0]) / top, 0.0, 1.0))
        assert ex.grasp_search.p_explore() == pytest.approx(min(want, 1.0)), name


def test_viewil_asks_its_probes_in_order_after_the_object_probe_misses():
    # a 2 cm camera bias puts the object probe off the 1.5 cm-wide grasp slab in some scenes: the grasp search then
    # asks the probes around it, in their order, before anything of its own
    probed = 0
    for seed in range(6):
        world, problem = setup(object_noise=0.02, seed=seed)
        reg = Registry()
        ex = reg.create("explorers", "viewil", problem, registry=reg, seed=seed, **FAST)
        probes = ex.probes
        # viewil's grid of 7 along the closing axis by 5 across it, less the object probe (rollout 1's grasp)
        assert probes.shape == (34, 3) and not np.any(np.all(np.isclose(probes, ex.first_probe), axis=1))
        first = ex.ask()
        assert np.allclose(first.positions_m[problem.subtask.grasp_index], ex.first_probe)
        fb = world.feedback(first)
        ex.tell(fb)  # the prior's replay, grasping at the object probe
        asked = []
        while ex.phase == "grasp" and len(asked) < len(probes):
            plan = ex.ask()
            asked.append(plan.positions_m[problem.subtask.grasp_index])
            fb = world.feedback(plan)
            ex.tell(fb)
        assert np.allclose(np.reshape(asked, (-1, 3)), probes[: len(asked)])
        probed += len(asked) > 0
    assert probed >= 2  # measured: 4 of these 6 scenes needed a probe past the object probe


def test_viewil_replays_the_prior_with_its_grasp_row_at_the_object_probe():
    # replay_grasp = "object": rollout 1 is the whole prior with its grasp row moved to the object's estimate, so a
    # probe that holds is also the first look at the task; one that misses is R_0 and the search's origin
    for seed in range(4):
        world, problem = setup(task="move", object_noise=0.0, seed=seed)
        prior = WORKSPACE.clip(problem.subtask.prior.hand.positions_m)
        g = problem.subtask.grasp_index
        reg = Registry()
        ours = reg.create("explorers", "viewil", problem, registry=reg, seed=seed, **FAST)
        paper_order = reg.create("explorers", "viewil", problem, registry=reg, seed=seed, replay_grasp="prior", **FAST)
        plan = ours.ask()
        assert np.array_equal(plan.index, np.arange(len(prior)))  # the whole prior
        assert np.allclose(plan.positions_m[g], ours.first_probe) and not np.allclose(prior[g], ours.first_probe)
        others = np.delete(np.arange(len(prior)), g)
        assert np.array_equal(plan.positions_m[others], paper_order.ask().positions_m[others])
        fb = world.feedback(plan)
        assert fb.holding[g + 1]  # an unbiased estimate holds
        ours.tell(fb)
        assert ours.phase == "task" and ours.rollouts == 1 and ours.grasp_search is None
        assert np.allclose(ours.grasp_point, ours.first_probe)
    # a missed probe joins the visited set; the probes around it follow, then the prior's grasp point, the
    # paper's origin, whose reward becomes R_0 (the QD search's variation stays relative to it)
    world, problem = setup(task="move", object_noise=0.02, seed=1)
    g = problem.subtask.grasp_index
    reg = Registry()
    ex = reg.create("explorers", "viewil", problem, registry=reg, seed=1, **FAST)

    def miss(plan):
        fb = world.feedback(plan)
        return replace(fb, holding=np.zeros(len(fb.holding), bool))

    first = miss(ex.ask())
    ex.tell(first)
    s = ex.grasp_search
    prior_grasp = WORKSPACE.clip(problem.subtask.prior.hand.positions_m)[g]
    assert np.allclose(s.visited, [prior_grasp, ex.first_probe])
    assert np.isnan(s.visited_rewards[0]) and s.visited_rewards[1] == first.rewards[g + 1]
    for probe in ex.probes:
        plan = ex.ask()
        assert np.allclose(plan.positions_m[g], probe) and s.last_mode == "first"
        ex.tell(miss(plan))
    plan = ex.ask()
    assert np.allclose(plan.positions_m[g], prior_grasp) and s.last_mode == "origin"
    told = miss(plan)
    ex.tell(told)
    assert s.visited_rewards[0] == told.rewards[g + 1] and len(s.visited) == 2 + len(ex.probes)
    assert s.p_explore() == pytest.approx(
        float(np.clip(ex.params.alpha * abs(s.visited_rewards[0]) / s.variation().max(), 0.0, 1.0))
    )  # viewil's sigma over |R_0|, R_0 the prior's
    ex.ask()
    assert s.last_mode in ("explore", "exploit")
    # without the object probe there is nothing else to replay: the prior's grasp row, as the paper's
    reg = Registry()
    off = reg.create("explorers", "viewil", problem, registry=reg, seed=1, object_first=False, **FAST)
    assert off.params.replay_grasp == "object" and off.first_probe is None
    assert np.allclose(
        off.replay_grasp_m, WORKSPACE.clip(problem.subtask.prior.hand.positions_m)[problem.subtask.grasp_index]
    )
