"""Baselines VIEW is compared with: replaying the prior as is, and one BO over the whole trajectory (no split)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from view_core.interfaces import ExplorationProblem, Explorer, Optimizer, Seed
from view_core.model import Box, Feedback, Phase, Plan
from view_core.registry import Registry
from viewil_explore.params import TASK_OPTIMIZER_DEFAULTS, UnifiedBOParams
from viewil_explore.plans import prior_positions, rows_plan
from viewil_explore.regions import grasp_box

__all__ = ["PriorReplay", "UnifiedBO"]


class _OnePlanExplorer(Explorer):
    """Bookkeeping for explorers without phases: done once a solution is set."""

    def __init__(self, problem: ExplorationProblem, *, registry: Registry, seed: Seed) -> None:
        super().__init__(problem, registry=registry, seed=seed)
        self._prior = prior_positions(problem)
        self._solution: Plan | None = None
        self.rollouts = 0

    @property
    def done(self) -> bool:
        return self._solution is not None

    @property
    def solution(self) -> Plan | None:
        return self._solution


class PriorReplay(_OnePlanExplorer):
    """Execute the prior once and take it as the answer: how far the prior alone gets.

    Its one rollout reports phase "grasp", like VIEW's first rollout (the same prior replay).
    """

    @property
    def phase(self) -> Phase:
        return "grasp"

    def _ask(self) -> Plan:
        return rows_plan(self.problem, self._prior, np.arange(self._prior.shape[0]))

    def _tell(self, feedback: Feedback) -> None:
        self.rollouts += 1
        self._solution = feedback.plan


class UnifiedBO(_OnePlanExplorer):
    """One optimizer over every waypoint after the start at once (dimension 3 (n - 1)): the no-split ablation.

    Each row is boxed ``prior +- delta_m`` within the workspace, x0 = the prior; the value is the sum over those
    rows of the rewards (``objective="reward"``, the paper's) or of minus the object errors (``"error"``, as viewil's
    task phase). Done when one rollout holds the object at row g+1 and has its last row under ``freeze_m``, a resting
    object within ``rest_m`` of the demonstration's height (``Feedback.solved_from``): the split explorers' success
    test, so the comparison is about the search, not the criterion.

    Parameters: ``UnifiedBOParams``: each row's box and the done test are the split explorers' (so the comparison
    is about the search, not the criterion), and the optimizer's defaults are their task phase's.
    """

    Params: ClassVar[type[UnifiedBOParams]] = UnifiedBOParams
    params: UnifiedBOParams

    def __init__(self, problem: ExplorationProblem, *, registry: Registry, seed: Seed, **params: Any) -> None:
        super().__init__(problem, registry=registry, seed=seed)
        p = self.params = UnifiedBOParams.parse(self, params)
        ws = problem.workspace
        rows = self._prior[1:]
        boxes = [Box(lower=x - p.delta_m, upper=x + p.delta_m).intersect(ws) for x in rows]
        # the grasp row searches VIEW's box B (hand point to object estimate, with any object cube), as the
        # reference code's unified BO did: without the object estimate the baseline would be a straw man
        sub = problem.subtask
        boxes[sub.grasp_index - 1] = grasp_box(
            self._prior[sub.grasp_index],
            sub.object_grasp_m,
            delta_m=p.grasp_delta_m,
            object_margin_m=p.object_margin_m,
            workspace=ws,
        )
        self.bounds = Box(
            lower=np.concatenate([b.lower for b in boxes]), upper=np.concatenate([b.upper for b in boxes])
        )
        (child,) = self.seed_sequence.spawn(1)
        given = p.optimizer_params
        settings = TASK_OPTIMIZER_DEFAULTS.get(p.optimizer, {}) if given is None else given
        self._opt = registry.create(Optimizer, p.optimizer, self.bounds, seed=child, x0=rows.reshape(-1), **settings)
        self._x: np.ndarray | None = None

    @property
    def phase(self) -> Phase:
        return "task"

    def _ask(self) -> Plan:
        self._x = np.asarray(self._opt.ask(), dtype=np.float64)
        pos = self._prior.copy()
        pos[1:] = self._x.reshape(-1, 3)
        return rows_plan(self.problem, pos, np.arange(pos.shape[0]))

    def _tell(self, feedback: Feedback) -> None:
        self.rollouts += 1
        assert self._x is not None
        values = feedback.rewards if self.params.objective == "reward" else -np.asarray(feedback.object_error_m)
        self._opt.tell(self._x, float(np.sum(values[1:])))
        p, sub = self.params, self.problem.subtask
        if feedback.solved_from(sub.grasp_index + 1, p.freeze_m, track_m=sub.prior.obj.positions_m, rest_m=p.rest_m):
            self._solution = feedback.plan
