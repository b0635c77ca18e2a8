"""The grasp/task split shared by VIEW and its "ours-bo" ablation (paper section 4.3).

Rollout 1 replays the whole prior: it is the first try of the grasp (the prior's grasp point, reward R_0 at row
g+1; or with ``replay_grasp = "object"`` the object's grasp estimate, whose reward the grasp search is given with
it, R_0 coming from the prior's grasp point later: ``ViewExplorer._grasp_search``). Until the robot holds the object
at row g+1, plans are the grasp rows 0..g+1 with row g replaced by the grasp search's candidate. Once it holds, row
g is fixed at that grasp (omega*_grasp) and the task rows g+1..n-1 are searched by one optimizer each
(``TaskSearch``) in full plans. Losing the object once in the task phase is only a low reward; a grasp that loses it
``regrasp_after`` rollouts in a row (a rim pinch that held for one motion but not for the task's) was not a grasp
after all, and the grasp search resumes where it stopped. With ``end_at_release`` every plan stops at the first
release after the grasp: past it the demonstrated object stands still, and a person's hand moving on from a cup
it set down would sweep a robot's open fingers through it (docs/decisions.md#split.end_at_release).
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, ClassVar

import numpy as np

from view_core.interfaces import ExplorationProblem, Explorer, Optimizer, Seed
from view_core.model import Box, Feedback, Phase, Plan
from view_core.registry import Registry
from viewil_explore.grasp import GraspSearch
from viewil_explore.params import TASK_OPTIMIZER_DEFAULTS, SplitParams
from viewil_explore.plans import prior_positions, rows_plan
from viewil_explore.regions import grasp_box, task_box
from viewil_explore.task import TaskSearch

__all__ = ["SplitExplorer", "TASK_OPTIMIZER_DEFAULTS"]


def _release_row(gripper: np.ndarray, grasp_index: int) -> int | None:
    """The release: the first row after the grasp whose gripper command is open; None when it never opens again."""
    opened = np.flatnonzero(np.asarray(gripper, dtype=np.float64)[grasp_index + 1 :] < 0.5)
    return int(grasp_index + 1 + opened[0]) if opened.size else None


class SplitExplorer(Explorer):
    """Base of the split explorers: the phase machine and the task phase (the core owns the ask/tell order).

    Subclasses set ``Params`` (a ``SplitParams``) and provide ``_grasp_search(r0)``: an ask/tell search with
    ``ask() -> (3,)`` and ``tell(reward)``. ``SplitParams`` documents the shared parameters; the reason behind each
    default, and which of them depart from the paper, is in docs/decisions.md (``split.*``).
    """

    Params: ClassVar[type[SplitParams]] = SplitParams
    params: SplitParams

    def __init__(self, problem: ExplorationProblem, *, registry: Registry, seed: Seed, **params: Any) -> None:
        super().__init__(problem, registry=registry, seed=seed)
        p = self.params = self.Params.parse(self, params)
        self._opt_seq, self._grasp_seq = self.seed_sequence.spawn(2)
        self._drops = 0
        self._r0: float | None = None
        self.task_optimizer_params = p.task_optimizer_settings()
        sub = problem.subtask
        self._g = int(sub.grasp_index)
        self._prior = prior_positions(problem)
        if p.direct_approach:
            self._prior[1 : self._g] = self._prior[0]
        release = _release_row(sub.prior.hand.gripper, self._g)
        if p.end_at_release and release is not None:
            self._prior = self._prior[: release + 1]
        self.box: Box = grasp_box(
            sub.prior.hand.positions_m[self._g],
            sub.object_grasp_m,
            delta_m=p.delta_m,
            object_margin_m=p.object_margin_m,
            workspace=problem.workspace,
        )
        self._state = "prior"
        self._search: GraspSearch | None = None
        self._task: TaskSearch | None = None
        self._grasp_point: np.ndarray | None = None
        self._solution: Plan | None = None
        self.rollouts = 0
        self.regrasps = 0

    # helpers ----------------------------------------------------------------------------------------------------
    def _optimizer(self, name: str, params: dict[str, Any], bounds: Box, x0: np.ndarray) -> Optimizer:
        """A new optimizer plugin, seeded with the next child of this explorer's optimizer seed."""
        (child,) = self._opt_seq.spawn(1)
        return self.registry.create(Optimizer, name, bounds, seed=child, x0=np.asarray(x0), **params)

    def _done_errors(self, feedback: Feedback) -> np.ndarray:
        """(M,) metres, per row, what the task phase's done test (freeze, thaw, solved) measures: here the observed 3-D
        object error; the paper's arm overrides it (``viewil_explore.view``, docs/decisions.md#split.done_on).
        """
        return self._with_rest(feedback, np.asarray(feedback.object_error_m, dtype=np.float64))

    def _with_rest(self, feedback: Feedback, errors_m: np.ndarray) -> np.ndarray:
        """``errors_m`` (M,) with the rest test (``rest_m``) folded in (``Feedback.done_errors_m``)."""
        p = self.params
        track = self.problem.subtask.prior.obj.positions_m
        return feedback.done_errors_m(track, freeze_m=p.freeze_m, rest_m=p.rest_m, errors_m=errors_m)

    def _task_values(self, feedback: Feedback) -> np.ndarray:
        """(M,) what the task optimizers maximise per row: the reward, or minus the object error in metres."""
        return feedback.rewards if self.params.task_objective == "reward" else -np.asarray(feedback.object_error_m)

    @abstractmethod
    def _grasp_search(self, r0: float) -> GraspSearch:
        """The grasp search after rollout 1 missed: ``r0`` is that rollout's reward at ``replay_grasp_m``."""

    @property
    def replay_grasp_m(self) -> np.ndarray:
        """(3,) rollout 1's grasp point: the prior's, or the object probe (``replay_grasp``)."""
        probe = self.first_probe
        if self.params.replay_grasp == "object" and probe is not None:
            return probe
        return self._prior[self._g].copy()

    @property
    def first_probe(self) -> np.ndarray | None:
        """(3,) the grasp search's first candidate with ``object_first`` (omega^o_grasp inside B), else None."""
        return self.box.clip(self.problem.subtask.object_grasp_m) if self.params.object_first else None

    @property
    def grasp_search(self) -> GraspSearch | None:
        """The grasp search (None before rollout 1 is told or when the prior's grasp held)."""
        return self._search

    @property
    def task_search(self) -> TaskSearch | None:
        return self._task

    @property
    def grasp_point(self) -> np.ndarray | None:
        """(3,) omega*_grasp once the grasp is solved, else None."""
        return None if self._grasp_point is None else self._grasp_point.copy()

    # Explorer ---------------------------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self._state == "done"

    @property
    def phase(self) -> Phase:
        return "grasp" if self._state in ("prior", "grasp") else "task"

    @property
    def solution(self) -> Plan | None:
        return self._solution

    def _ask(self) -> Plan:
        n = self._prior.shape[0]
        if self._state == "prior":
            pos = self._prior.copy()
            pos[self._g] = self.replay_grasp_m
            return rows_plan(self.problem, pos, np.arange(n))
        if self._state == "grasp":
            rows = np.arange(self._g + 2)
            pos = self._prior[rows].copy()
            assert self._search is not None
            pos[self._g] = self._search.ask()
            return rows_plan(self.problem, pos, rows)
        assert self._task is not None and self._grasp_point is not None
        pos = self._prior.copy()
        pos[self._g] = self._grasp_point
        pos[self._g + 1 :] = self._task.ask()
        return rows_plan(self.problem, pos, np.arange(n))

    def _tell(self, feedback: Feedback) -> None:
        self.rollouts += 1
        k = self._g + 1
        reward = float(feedback.rewards[k])
        held = feedback.held_at(k)
        if self._state == "prior":
            self._r0 = reward
            if held:
                self._grasp_solved(feedback)
            else:
                self._search = self._grasp_search(reward)
                self._state = "grasp"
        elif self._state == "grasp":
            assert self._search is not None
            self._search.tell(reward)
            if held:
                self._grasp_solved(feedback)
        else:
            assert self._task is not None
            self._task.tell(self._task_values(feedback)[k:], self._done_errors(feedback)[k:])
            self._drops = 0 if held and not self._tipped(feedback) else self._drops + 1
            if self._task.solved:
                self._finish(feedback.plan)
            elif self.params.regrasp_after and self._drops >= self.params.regrasp_after:
                self._regrasp()

    def _tipped(self, feedback: Feedback) -> bool:
        """The rollout left the object lower than it started by ``regrasp_on_tip_m`` (a cup set down on its side)."""
        drop_m = self.params.regrasp_on_tip_m
        r = feedback.rollout
        return drop_m > 0 and float(r.object_start_m[2] - r.object_final_m[2]) > drop_m

    def _grasp_solved(self, feedback: Feedback) -> None:
        """Fix omega*_grasp, start the task search and learn from what this rollout already showed of the task."""
        plan = feedback.plan
        self._grasp_point = plan.positions_m[self._g].copy()
        n, k = self._prior.shape[0], self._g + 1
        task_rows = np.arange(k, n)
        prior_x = self._prior[task_rows]
        ws = self.problem.workspace
        p = self.params
        x0 = self._corrected_start(feedback, task_rows, prior_x) if p.correct_start else prior_x
        demo = np.asarray(self.problem.subtask.prior.obj.positions_m)[task_rows]
        boxes = [
            task_box(x, o, delta_m=p.task_delta_m, object_margin_m=p.task_object_margin_m, workspace=ws)
            for x, o in zip(x0, demo, strict=True)
        ]
        self._task = TaskSearch(
            x0_m=x0,
            boxes=boxes,
            make_optimizer=lambda b, x: self._optimizer(p.task_optimizer, self.task_optimizer_params, b, x),
            freeze_m=p.freeze_m,
        )
        m = len(plan)
        covered = task_rows < m
        pos = np.zeros((task_rows.size, 3))
        rew = np.zeros(task_rows.size)
        err = np.full(task_rows.size, np.inf)
        pos[covered] = plan.positions_m[task_rows[covered]]
        rew[covered] = self._task_values(feedback)[task_rows[covered]]
        err[covered] = self._done_errors(feedback)[task_rows[covered]]
        self._task.prefeed(covered, pos, rew, err)
        if self._task.solved:
            self._finish(plan)
        else:
            self._state = "task"

    def _corrected_start(self, feedback: Feedback, task_rows: np.ndarray, prior_x: np.ndarray) -> np.ndarray:
        """Each task row's first point: where the hand must be for the held object to sit on the demonstration.

        The grasp-success rollout shows where the object sits in the hand: the offset o = object - hand (3-D, the
        hand being where the robot reports it arrived) at the last row up to this one where it was held (or at
        the rollout's last held row, for rows it did not reach). Carried rigidly, the object is on the
        demonstration's point d when the hand is at d - o, so that row's optimizer starts there (inside the
        workspace) and its box is centred there.
        At a held row this is the hand moved back by the object's miss; at the release, and at held rows the grasp
        rollout never visited (everything after row g+1), it is the held offset carried forward: the prior's
        point, off by the full prior noise, is a worse start. Rows after the release no longer carry the object:
        they keep the prior's motion away from the release row, moved with it (the held offset would send the
        open hand back down onto the cup it just set down). Rows the rollout already brought under ``freeze_m``
        keep the prior's point, and so does every row when the object was never seen held.
        """
        hand = np.asarray(feedback.rollout.ee_positions_m)
        obj = np.asarray(feedback.rollout.object_positions_m)
        errors = self._done_errors(feedback)
        demo = np.asarray(self.problem.subtask.prior.obj.positions_m)
        held = np.asarray(feedback.holding, dtype=bool) & (not feedback.object_lost)
        m = len(feedback.plan)
        x0 = prior_x.copy()
        release = _release_row(self.problem.subtask.prior.hand.gripper, self._g)
        for j, row in enumerate(task_rows):
            if release is not None and row > release:
                r = release - int(task_rows[0])  # the release's index into task_rows
                x0[j] = self.problem.workspace.clip(x0[r] + prior_x[j] - prior_x[r])
                continue
            if row < m and errors[row] < self.params.freeze_m:
                continue
            held_so_far = np.flatnonzero(held[: min(row, m - 1) + 1])
            if held_so_far.size == 0:
                continue
            h = int(held_so_far[-1])
            x0[j] = self.problem.workspace.clip(demo[row] - (obj[h] - hand[h]))
        return x0

    def _regrasp(self) -> None:
        """Reject the grasp and resume the grasp search (created now if the prior's own grasp had held)."""
        if self._search is None:
            assert self._r0 is not None
            self._search = self._grasp_search(self._r0)
        self._grasp_point = None
        self._task = None
        self._drops = 0
        self.regrasps += 1
        self._state = "grasp"

    def _finish(self, plan: Plan) -> None:
        self._solution = plan
        self._state = "done"
