"""Baselines VIEW is compared with: replaying the prior as is, and one BO over the whole trajectory (no split)."""

from __future__ import annotations

from typing import Any

import numpy as np

from view_core.errors import AskTellOrderError, ShapeError, SpecError
from view_core.interfaces import ExplorationProblem, Explorer, Seed
from view_core.model import Box, Feedback, Plan
from view_core.registry import Registry
from viewil_explore._common import OrderGuard, check_real, seed_sequence
from viewil_explore.plans import prior_positions, rows_plan, same_plan
from viewil_explore.regions import grasp_box
from viewil_explore.split import TASK_OPTIMIZER_DEFAULTS

__all__ = ["PriorReplay", "UnifiedBO"]


class _OnePlanExplorer(Explorer):
    """Order checks and bookkeeping for explorers without phases."""

    def __init__(self, problem: ExplorationProblem, *, registry: Registry, seed: Seed) -> None:
        if not isinstance(problem, ExplorationProblem):
            got = type(problem).__name__
            raise SpecError(f"{type(self).__name__}.problem: expected an ExplorationProblem, got {got}")
        self.problem = problem
        self._registry = registry
        self._seq = seed_sequence(seed)
        self._prior = prior_positions(problem)
        self._guard = OrderGuard(type(self).__name__)
        self._solution: Plan | None = None
        self.rollouts = 0

    @property
    def done(self) -> bool:
        return self._solution is not None

    @property
    def solution(self) -> Plan | None:
        return self._solution

    def _check_ask(self) -> None:
        self._guard.check_ask()
        if self.done:
            raise AskTellOrderError(f"{type(self).__name__}: ask() after the subtask was solved; read .solution")

    def _check_tell(self, feedback: Feedback) -> Plan:
        plan = self._guard.check_tell()
        if not isinstance(feedback, Feedback):
            raise ShapeError(f"{type(self).__name__}.tell: expected a Feedback, got {type(feedback).__name__}")
        if not same_plan(plan, feedback.plan):
            raise self._guard.mismatch("plan", plan.positions_m.tolist(), feedback.plan.positions_m.tolist())
        self.rollouts += 1
        return self._guard.told()


class PriorReplay(_OnePlanExplorer):
    """Execute the prior once and take it as the answer: how far the prior alone gets.

    Its one rollout reports phase "grasp", like VIEW's first rollout (the same prior replay).
    """

    def __init__(self, problem: ExplorationProblem, *, registry: Registry, seed: Seed) -> None:
        super().__init__(problem, registry=registry, seed=seed)

    @property
    def phase(self) -> str:
        return "grasp"

    def ask(self) -> Plan:
        self._check_ask()
        return self._guard.asked(rows_plan(self.problem, self._prior, np.arange(self._prior.shape[0])))

    def tell(self, feedback: Feedback) -> None:
        self._solution = self._check_tell(feedback)


class UnifiedBO(_OnePlanExplorer):
    """One optimizer over every waypoint after the start at once (dimension 3 (n - 1)): the no-split ablation.

    Each row is boxed ``prior +- delta_m`` within the workspace, x0 = the prior; the value is the sum over those
    rows of minus the object error (``objective="error"``, as the split explorers' task phase) or of the rewards
    (``"reward"``). Done when one rollout holds the object at row g+1 and has every task row (g+1..n-1) under
    ``freeze_m``: the split explorers' success test, so the comparison is about the search, not the criterion
    (rows before the grasp see a static object, whose error is ~0: the camera's bias cancels).

    optimizer="bo", optimizer_params=None: the plugin and its parameters; None means the split explorers' task
    defaults (``TASK_OPTIMIZER_DEFAULTS``), since the summed reward is dense like theirs. BO's ask cost grows with
    dimension and history; the learn loop's rollout budget bounds the history.
    delta_m=0.3: the split explorers' task box half-width, so both search the same region per row.
    grasp_delta_m=0.05, object_margin_m=0.07: the grasp row's box is VIEW's box B (``regions.grasp_box``).
    freeze_m=0.025, objective="error": the split explorers' defaults (see ``SplitExplorer``).
    """

    def __init__(
        self,
        problem: ExplorationProblem,
        *,
        registry: Registry,
        seed: Seed,
        optimizer: str = "bo",
        optimizer_params: dict[str, Any] | None = None,
        delta_m: float = 0.3,
        grasp_delta_m: float = 0.05,
        object_margin_m: float = 0.07,
        freeze_m: float = 0.025,
        objective: str = "error",
    ) -> None:
        super().__init__(problem, registry=registry, seed=seed)
        self.delta_m = check_real("UnifiedBO", "delta_m", delta_m, low=0.0)
        self.freeze_m = check_real("UnifiedBO", "freeze_m", freeze_m, low=0.0, strict=True)
        if objective not in ("error", "reward"):
            raise SpecError(f"UnifiedBO.objective: expected 'error' or 'reward', got {objective!r}", key="objective")
        self.objective = objective
        ws = problem.workspace
        rows = self._prior[1:]
        boxes = [Box(lower=p - self.delta_m, upper=p + self.delta_m).intersect(ws) for p in rows]
        # the grasp row searches VIEW's box B (hand point to object estimate, united with the object cube), as the
        # reference code's unified BO did: without the object estimate the baseline would be a straw man
        sub = problem.subtask
        boxes[sub.grasp_index - 1] = grasp_box(
            self._prior[sub.grasp_index],
            sub.object_grasp_m,
            delta_m=grasp_delta_m,
            object_margin_m=object_margin_m,
            workspace=ws,
        )
        self.bounds = Box(
            lower=np.concatenate([b.lower for b in boxes]), upper=np.concatenate([b.upper for b in boxes])
        )
        (child,) = self._seq.spawn(1)
        params = TASK_OPTIMIZER_DEFAULTS.get(optimizer, {}) if optimizer_params is None else optimizer_params
        self._opt = registry.create("optimizers", optimizer, self.bounds, seed=child, x0=rows.reshape(-1), **params)
        self._x: np.ndarray | None = None

    @property
    def phase(self) -> str:
        return "task"

    def ask(self) -> Plan:
        self._check_ask()
        self._x = np.asarray(self._opt.ask(), dtype=np.float64)
        pos = self._prior.copy()
        pos[1:] = self._x.reshape(-1, 3)
        return self._guard.asked(rows_plan(self.problem, pos, np.arange(pos.shape[0])))

    def tell(self, feedback: Feedback) -> None:
        plan = self._check_tell(feedback)
        assert self._x is not None
        values = feedback.rewards if self.objective == "reward" else -np.asarray(feedback.object_error_m)
        self._opt.tell(self._x, float(np.sum(values[1:])))
        k = self.problem.subtask.grasp_index + 1
        held = bool(feedback.holding[k]) and not feedback.object_lost
        if held and bool(np.all(feedback.object_error_m[k:] < self.freeze_m)):
            self._solution = plan
