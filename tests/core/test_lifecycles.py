"""The lifecycles the core owns: Optimizer and Explorer ask/tell, plugin parameter models, the shared helpers."""

from dataclasses import replace

import numpy as np
import pytest
from pydantic import Field

from view_core.errors import AskTellOrderError, ConfigError, PluginContractError, ShapeError
from view_core.interfaces import ExplorationProblem, Explorer, Optimizer
from view_core.model import Box, Feedback, ObjectTrack, Plan, Prior, RolloutResult, Subtask, Trajectory
from view_core.params import Params, plugin_field, plugin_params_field
from view_core.registry import Registry

UNIT = Box(lower=np.zeros(2), upper=np.ones(2))


class Walk(Optimizer):
    """Steps +0.3 along x from the lower corner, so points can leave the box (the core clips them)."""

    def __init__(self, bounds, *, seed, x0=None):
        super().__init__(bounds, seed=seed, x0=x0)
        self.at = bounds.lower.copy()
        self.told = []

    def _ask(self):
        self.at = self.at + [0.3, 0.0]
        return self.at

    def _tell(self, x, value):
        self.told.append((x.tolist(), value))


def test_optimizer_returns_x0_first_then_clipped_asks_and_keeps_the_best():
    opt = Walk(UNIT, seed=0, x0=np.array([0.5, 0.5]))
    assert opt.ask().tolist() == [0.5, 0.5]
    opt.tell(np.array([0.5, 0.5]), 1.0)
    xs = []
    for value in (2.0, 0.5, 3.0, -1.0):
        x = opt.ask()
        xs.append(x.tolist())
        opt.tell(x, value)
    assert np.allclose(xs, [[0.3, 0.0], [0.6, 0.0], [0.9, 0.0], [1.0, 0.0]])  # the last one clipped into the box
    assert opt.best[1] == 3.0 and np.allclose(opt.best[0], [0.9, 0.0]) and opt.n_told == 5
    assert opt.told[0] == ([0.5, 0.5], 1.0)


def test_optimizer_order_rules_change_no_state():
    opt = Walk(UNIT, seed=0)
    with pytest.raises(AskTellOrderError, match="Walk: tell\\(\\) was called without calling ask\\(\\)"):
        opt.tell(np.zeros(2), 1.0)
    x = opt.ask()
    with pytest.raises(AskTellOrderError, match="ask\\(\\) was called twice"):
        opt.ask()
    with pytest.raises(AskTellOrderError, match="other than the one the pending ask"):
        opt.tell(x + 0.1, 1.0)
    for bad in (float("nan"), float("inf"), "1.0", None, True):
        with pytest.raises(ShapeError, match="finite number"):
            opt.tell(x, bad)
    assert opt.told == [] and opt.pending is not None
    opt.tell(x, 1.0)
    assert opt.told == [(x.tolist(), 1.0)] and opt.pending is None


def test_optimizer_checks_its_bounds_x0_and_the_plugins_points():
    with pytest.raises(ConfigError, match="Walk.bounds: expected a view_core Box"):
        Walk([0, 1], seed=0)
    with pytest.raises(ShapeError, match="outside the bounds"):
        Walk(UNIT, seed=0, x0=np.array([2.0, 0.0]))
    with pytest.raises(ConfigError, match="Walk.seed"):
        Walk(UNIT, seed=-1)

    class Wrong(Walk):
        def _ask(self):
            return np.array([np.nan, 0.0])

    with pytest.raises(PluginContractError, match="Wrong._ask: expected a finite \\(2,\\) point"):
        Wrong(UNIT, seed=0).ask()

    class Forgot(Optimizer):
        def __init__(self, bounds, *, seed, x0=None):
            pass

        def _ask(self):
            return np.zeros(2)

    with pytest.raises(PluginContractError, match="Optimizer.__init__ was not called"):
        Forgot(UNIT, seed=0).ask()


def problem() -> ExplorationProblem:
    t = np.arange(4) * 0.5
    pos = np.array([[0.3, 0.0, 0.4], [0.5, 0.0, 0.1], [0.5, 0.1, 0.2], [0.5, 0.2, 0.1]])
    hand = Trajectory(times_s=t, positions_m=pos, contact=[False, True, True, False], gripper=[0, 1, 1, 0])
    obj = ObjectTrack(tag="cup", times_s=t, positions_m=np.repeat([[0.5, 0.0, 0.05]], 4, axis=0))
    ws = Box(lower=np.array([0.2, -0.4, 0.0]), upper=np.array([0.8, 0.4, 0.5]))
    return ExplorationProblem(
        subtask=Subtask(prior=Prior(hand=hand, obj=obj), grasp_index=1), workspace=ws, reward_unit="m"
    )


def feedback(plan: Plan, *, holding=None, errors=None, lost=False) -> Feedback:
    m = len(plan)
    rollout = RolloutResult(
        ee_positions_m=plan.positions_m,
        object_positions_m=np.zeros((m, 3)),
        holding=np.zeros(m, bool),
        object_start_m=np.zeros(3),
        object_final_m=np.zeros(3),
        object_upright=True,
    )
    holding = np.zeros(m, bool) if holding is None else holding
    errors = np.full(m, 0.1) if errors is None else errors
    return Feedback(
        plan=plan, rewards=-errors, object_error_m=errors, holding=holding, object_lost=lost, rollout=rollout
    )


class TwoTries(Explorer):
    """Replays the prior; done after its second rollout."""

    def __init__(self, problem, *, registry, seed):
        super().__init__(problem, registry=registry, seed=seed)
        self.told = 0

    def _ask(self):
        h = self.problem.subtask.prior.hand
        return Plan(positions_m=h.positions_m, gripper=h.gripper, index=np.arange(len(h)))

    def _tell(self, feedback):
        self.told += 1

    @property
    def done(self):
        return self.told >= 2

    @property
    def phase(self):
        return "grasp"

    @property
    def solution(self):
        return self.pending if self.done else None


def test_explorer_order_type_and_done_rules():
    ex = TwoTries(problem(), registry=Registry(), seed=0)
    with pytest.raises(AskTellOrderError, match="without calling ask"):
        ex.tell(None)
    plan = ex.ask()
    with pytest.raises(AskTellOrderError, match="twice"):
        ex.ask()
    with pytest.raises(ShapeError, match="TwoTries.tell: expected a Feedback, got dict"):
        ex.tell({"plan": plan})
    other = Plan(positions_m=plan.positions_m + 0.01, gripper=plan.gripper, index=plan.index)
    with pytest.raises(AskTellOrderError, match="a plan other than the one the pending ask"):
        ex.tell(feedback(other))
    assert ex.told == 0
    ex.tell(feedback(plan))
    ex.tell(feedback(ex.ask()))
    with pytest.raises(AskTellOrderError, match="ask\\(\\) after the subtask was solved"):
        ex.ask()


def test_explorer_checks_its_problem_and_the_plugins_plans():
    with pytest.raises(ConfigError, match="TwoTries.problem: expected an ExplorationProblem, got dict"):
        TwoTries({}, registry=Registry(), seed=0)

    class NotAPlan(TwoTries):
        def _ask(self):
            return [[0.0, 0.0, 0.0]]

    with pytest.raises(PluginContractError, match="NotAPlan._ask: expected a Plan, got list"):
        NotAPlan(problem(), registry=Registry(), seed=0).ask()


def test_plan_and_feedback_helpers():
    h = problem().subtask.prior.hand
    plan = Plan(positions_m=h.positions_m, gripper=h.gripper, index=np.arange(4))
    assert plan.same_as(Plan(positions_m=h.positions_m + 1e-10, gripper=h.gripper, index=np.arange(4)))
    assert not plan.same_as(Plan(positions_m=h.positions_m + 1e-6, gripper=h.gripper, index=np.arange(4)))
    assert not plan.same_as(Plan(positions_m=h.positions_m, gripper=h.gripper, index=np.arange(1, 5)))
    held = np.array([False, True, True, False])
    fb = feedback(plan, holding=held, errors=np.array([0.0, 0.0, 0.01, 0.02]))
    assert fb.held_at(1) and not fb.held_at(3)
    assert fb.solved_from(2, freeze_m=0.025) and not fb.solved_from(3, freeze_m=0.025)  # not held at row 3
    assert fb.solved_from(1, freeze_m=0.025) and not fb.solved_from(1, freeze_m=0.015)
    # only the last row, where the object ends, is judged
    assert feedback(plan, holding=held, errors=np.array([0.0, 0.05, 0.05, 0.01])).solved_from(1, freeze_m=0.025)
    assert not feedback(plan, holding=held, errors=np.zeros(4), lost=True).solved_from(1, freeze_m=0.025)


def test_the_done_test_holds_a_resting_object_to_rest_m_in_height():
    # the demonstrated cup rests at rows 0, 1 and 3 (row 3 0.5 cm up, as a push ends) and is carried at row 2
    h = problem().subtask.prior.hand
    plan = Plan(positions_m=h.positions_m, gripper=h.gripper, index=np.arange(4))
    track = np.array([[0.5, 0.0, 0.05], [0.5, 0.0, 0.05], [0.5, 0.1, 0.15], [0.5, 0.2, 0.055]])
    seen = track + [[0.0, 0.0, 0.0], [0.0, 0.0, 0.01], [0.0, 0.0, 0.02], [0.004, 0.0, 0.02]]
    errors = np.linalg.norm(seen - track, axis=1)
    base = feedback(plan, holding=np.array([False, True, True, True]), errors=errors)
    fb = replace(base, rollout=replace(base.rollout, object_positions_m=seen))
    scale = 0.025 / 0.015
    # resting rows: the height miss scaled so that 1.5 cm reads as freeze_m; the carried row keeps its 3-D error
    np.testing.assert_allclose(
        fb.done_errors_m(track, freeze_m=0.025, rest_m=0.015), [0.0, 0.01 * scale, errors[2], 0.02 * scale]
    )
    np.testing.assert_array_equal(fb.done_errors_m(track, freeze_m=0.025, rest_m=0.0), errors)
    assert fb.solved_from(1, 0.025) and not fb.solved_from(1, 0.025, track_m=track, rest_m=0.015)
    # a rollout of the whole plan has earlier subtasks' rows first: this plan's are its last 4
    earlier = np.vstack([np.full((2, 3), 9.0), seen])
    rollout = RolloutResult(
        ee_positions_m=np.vstack([np.zeros((2, 3)), h.positions_m]),
        object_positions_m=earlier,
        holding=np.zeros(6, bool),
        object_start_m=np.zeros(3),
        object_final_m=np.zeros(3),
        object_upright=True,
    )
    whole = replace(fb, rollout=rollout).done_errors_m(track, freeze_m=0.025, rest_m=0.015)
    np.testing.assert_allclose(whole, [0.0, 0.01 * scale, errors[2], 0.02 * scale])


class Knobs(Params):
    speed_mps: float = Field(0.4, gt=0)
    steps: int = Field(3, ge=1)
    on: bool = True
    eye_m: tuple[float, float, float] = (0.0, 0.0, 1.0)
    helper: str = plugin_field("samplers", "view", "a nested plugin")
    helper_params: dict | None = plugin_params_field("helper", "its parameters")


@pytest.mark.parametrize(
    ("values", "match"),
    [
        ({"speed_mps": True}, "Knob.speed_mps: Input should be a valid number, got True"),
        ({"steps": "5"}, "Knob.steps: Input should be a valid integer, got '5'"),
        ({"steps": 2.0}, "Knob.steps: Input should be a valid integer, got 2.0"),
        ({"speed_mps": float("inf")}, "Knob.speed_mps: Input should be a finite number, got inf"),
        ({"speed_mps": 0}, "Knob.speed_mps: Input should be greater than 0, got 0"),
        ({"on": "false"}, "Knob.on: Input should be a valid boolean, got 'false'"),
        ({"on": 1}, "Knob.on: Input should be a valid boolean, got 1"),
        ({"eye_m": [1, 2]}, "Knob.eye_m"),
        ({"spede_mps": 1.0}, "Knob.spede_mps: unknown parameter; Knob accepts speed_mps, steps, on, eye_m"),
    ],
)
def test_params_are_strict_finite_and_bounded(values, match):
    with pytest.raises(ConfigError, match=match.replace("(", "\\(").replace(")", "\\)")) as info:
        Knobs.parse("Knob", values)
    assert info.value.key == next(iter(values))


def test_params_take_numpy_scalars_and_toml_arrays_and_are_frozen():
    k = Knobs.parse(
        "Knob", {"speed_mps": np.float32(0.5), "steps": np.int64(4), "on": np.bool_(False), "eye_m": [1, 2, 3]}
    )
    assert (k.speed_mps, k.steps, k.on, k.eye_m) == (0.5, 4, False, (1.0, 2.0, 3.0))
    assert type(k.steps) is int and type(k.on) is bool
    with pytest.raises(Exception, match="frozen"):
        k.steps = 5  # type: ignore[misc]
