"""The grasp/task split shared by VIEW and its "ours-bo" ablation (paper section 4.3).

Rollout 1 replays the whole prior: it is the first try of the grasp (the prior's grasp point, reward R_0 at row
g+1). Until the robot holds the object at row g+1, plans are the grasp rows 0..g+1 with row g replaced by the grasp
search's candidate. Once it holds, row g is fixed at that grasp (omega*_grasp) and the task rows g+1..n-1 are searched
by one optimizer each (``TaskSearch``) in full plans. Losing the object once in the task phase is only a low
reward; a grasp that loses it ``regrasp_after`` rollouts in a row (a rim pinch that held for one motion but not for
the task's) was not a grasp after all, and the grasp search resumes where it stopped.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from view_core.errors import AskTellOrderError, ShapeError, SpecError
from view_core.interfaces import ExplorationProblem, Explorer, Optimizer, Seed
from view_core.model import Box, Feedback, Plan
from view_core.registry import Registry
from viewil_explore._common import OrderGuard, check_bool, check_real, seed_sequence
from viewil_explore.plans import prior_positions, rows_plan, same_plan
from viewil_explore.regions import grasp_box
from viewil_explore.task import TaskSearch

__all__ = ["SplitExplorer", "TASK_OPTIMIZER_DEFAULTS"]

#: parameters used when ``task_optimizer_params`` is None, per optimizer plugin (others get the plugin's defaults)
TASK_OPTIMIZER_DEFAULTS: dict[str, dict[str, Any]] = {"bo": {"kappa": 1.0}}


class SplitExplorer(Explorer):
    """Base of the split explorers: the phase machine, the task phase and the order checks.

    Subclasses provide ``_grasp_search(r0)``: an object with ``propose() -> (3,)`` and ``observe(reward)``.

    Shared parameters (defaults and why):
      delta_m=0.05: how far B extends past hand and object along their diagonal (the paper's +5 cm; SIM-NOTES'
        random-search baseline box).
      object_margin_m=0.07: the cube around the object estimate united into B (the reference code's +-7 cm): it
        covers a cup-sized object whatever the hand prior's error.
      task_optimizer="bo", task_optimizer_params=None: the per-row task optimizer plugin and its parameters; None
        means ``TASK_OPTIMIZER_DEFAULTS`` (for "bo": UCB kappa 1.0 instead of 2.576, because task rewards are dense
        and smooth, so exploiting pays: 13 vs 22 asks to reach 2 cm from a waypoint 0.1 m/axis off, 20 seeds).
      task_delta_m=0.3: half-width of each task row's box around its start (see correct_start): 2 sigma at the
        default prior noise of 0.15 m per axis, for when the start is the prior's point (a box that misses the true
        waypoint can never freeze the row).
      freeze_m=0.025: a task row freezes under this object error, metres. Success is judged at 4 cm from the goal;
        the error compares the object as the camera saw it in the demonstration and in the rollout (a bias the two
        share cancels), and a placed object shifts 0.25-1.1 cm in the grasp (SIM-NOTES), so 2.5 cm leaves room for
        both while rows that only touch the table (a push held ~0.5 cm above it, a place) can still get under it.
      task_objective="error": what each task optimizer maximises: minus its row's object error in metres, the
        quantity ``freeze_m`` judges; or "reward", the row's reward (the paper: pixels). With one fixed camera the
        pixel reward cannot see an error along the camera's line of sight, so a carried row off in depth can never
        get under ``freeze_m`` by pixels (on the learn loop's fake world, move: 5/12 trials done with "reward", 9/12
        with "error", median task rollouts 48 vs 11.5). The grasp phase always uses the reward.
      correct_start=True: each task optimizer starts where the grasp-success rollout says the hand must be for the
        held object to sit on the demonstration's track (``_corrected_start``), rather than at the prior's point,
        and its box is centred there: the object's track is off by ~1 cm where the hand prior is off by sigma, and
        a box around the prior misses the true waypoint on some axis for ~14% of rows at 2 sigma. Not in the
        paper, which starts BO at the prior.
      object_first=True: the grasp search's first candidate (rollout 2, after the prior's replay missed) is the
        object's own grasp estimate omega^o_grasp, one corner of the paper's box B; the search then goes on from
        both points. The hand prior carries the full noise (sigma per axis), the object estimate only the camera's
        deprojection error (~1 cm), and a top-down grasp succeeds within a slab ~6 x 2-3 x 9 cm around the cup
        (SIM-NOTES: sampling around an object estimate accurate to ~1 cm finds the grasp in <= 3 rollouts). Not in
        the paper, whose search reaches the object's corner of B only after the distance rule has spread over B.
      direct_approach=True: rows strictly between the start and the grasp (approach points SQUISH-E keeps when the
        prior's path to the grasp bends, as under the tanh field) are held at the start in every plan, so the robot
        reaches each grasp candidate from the start its own way (pre-grasp above it, vertical descent), as it does
        when the prior has no approach point. Those rows are never searched and carry the prior's noise; one that
        lands beside the object at its height knocks it before the grasp (residual study, tanh field, pick: 3 of
        50 corrected priors then never grasped in 100 rollouts). The paper: "the approach used to reach the object
        is less important as long as the grasp is successful".
      regrasp_after=3: consecutive task rollouts without the object held at row g+1 after which the grasp is
        rejected and the grasp search resumes (0 never resumes it). One drop can come from a task optimizer's wild
        ask; three in a row mean the grasp itself is marginal (seen in the simulated world: a rim pinch that held
        for the prior's lift and for nothing else, which otherwise spent the rest of the budget in the task phase).
    """

    def __init__(
        self,
        problem: ExplorationProblem,
        *,
        registry: Registry,
        seed: Seed,
        delta_m: float = 0.05,
        object_margin_m: float = 0.07,
        task_optimizer: str = "bo",
        task_optimizer_params: dict[str, Any] | None = None,
        task_delta_m: float = 0.3,
        freeze_m: float = 0.025,
        task_objective: str = "error",
        regrasp_after: int = 3,
        correct_start: bool = True,
        object_first: bool = True,
        direct_approach: bool = True,
    ) -> None:
        if not isinstance(problem, ExplorationProblem):
            got = type(problem).__name__
            raise SpecError(f"{type(self).__name__}.problem: expected an ExplorationProblem, got {got}")
        owner = type(self).__name__
        self.problem = problem
        self._registry = registry
        self._seq = seed_sequence(seed)
        self._opt_seq, self._grasp_seq = self._seq.spawn(2)
        self.delta_m = check_real(owner, "delta_m", delta_m, low=0.0)
        self.object_margin_m = check_real(owner, "object_margin_m", object_margin_m, low=0.0)
        self.task_delta_m = check_real(owner, "task_delta_m", task_delta_m, low=0.0)
        self.freeze_m = check_real(owner, "freeze_m", freeze_m, low=0.0, strict=True)
        self.task_optimizer = task_optimizer
        if task_objective not in ("error", "reward"):
            raise SpecError(
                f"{owner}.task_objective: expected 'error' or 'reward', got {task_objective!r}", key="task_objective"
            )
        self.task_objective = task_objective
        if isinstance(regrasp_after, bool) or not isinstance(regrasp_after, int) or regrasp_after < 0:
            raise SpecError(f"{owner}.regrasp_after: expected an int >= 0, got {regrasp_after!r}", key="regrasp_after")
        self.regrasp_after = regrasp_after
        self.correct_start = check_bool(owner, "correct_start", correct_start)
        self.object_first = check_bool(owner, "object_first", object_first)
        self._drops = 0
        self._r0: float | None = None
        self.task_optimizer_params = dict(
            TASK_OPTIMIZER_DEFAULTS.get(task_optimizer, {}) if task_optimizer_params is None else task_optimizer_params
        )
        sub = problem.subtask
        self._g = int(sub.grasp_index)
        self._prior = prior_positions(problem)
        self.direct_approach = check_bool(owner, "direct_approach", direct_approach)
        if self.direct_approach:
            self._prior[1 : self._g] = self._prior[0]
        self.box: Box = grasp_box(
            sub.prior.hand.positions_m[self._g],
            sub.object_grasp_m,
            delta_m=self.delta_m,
            object_margin_m=self.object_margin_m,
            workspace=problem.workspace,
        )
        self._guard = OrderGuard(owner)
        self._state = "prior"
        self._search: Any = None
        self._task: TaskSearch | None = None
        self._grasp_point: np.ndarray | None = None
        self._solution: Plan | None = None
        self.rollouts = 0
        self.regrasps = 0

    # helpers ----------------------------------------------------------------------------------------------------
    def _optimizer(self, name: str, params: dict[str, Any], bounds: Box, x0: np.ndarray) -> Optimizer:
        """A new optimizer plugin, seeded with the next child of this explorer's optimizer seed."""
        (child,) = self._opt_seq.spawn(1)
        return self._registry.create("optimizers", name, bounds, seed=child, x0=np.asarray(x0), **params)

    def _task_values(self, feedback: Feedback) -> np.ndarray:
        """(M,) what the task optimizers maximise per row: the reward, or minus the object error in metres."""
        return feedback.rewards if self.task_objective == "reward" else -np.asarray(feedback.object_error_m)

    def _grasp_search(self, r0: float) -> Any:
        raise NotImplementedError

    @property
    def first_probe(self) -> np.ndarray | None:
        """(3,) the grasp search's first candidate with ``object_first`` (omega^o_grasp inside B), else None."""
        return self.box.clip(self.problem.subtask.object_grasp_m) if self.object_first else None

    @property
    def grasp_search(self) -> Any:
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
    def phase(self) -> str:
        return "grasp" if self._state in ("prior", "grasp") else "task"

    @property
    def solution(self) -> Plan | None:
        return self._solution

    def ask(self) -> Plan:
        self._guard.check_ask()
        n = self._prior.shape[0]
        if self._state == "done":
            raise AskTellOrderError(f"{type(self).__name__}: ask() after the subtask was solved; read .solution")
        if self._state == "prior":
            plan = rows_plan(self.problem, self._prior, np.arange(n))
        elif self._state == "grasp":
            rows = np.arange(self._g + 2)
            pos = self._prior[rows].copy()
            pos[self._g] = self._search.propose()
            plan = rows_plan(self.problem, pos, rows)
        else:
            assert self._task is not None and self._grasp_point is not None
            pos = self._prior.copy()
            pos[self._g] = self._grasp_point
            pos[self._g + 1 :] = self._task.propose()
            plan = rows_plan(self.problem, pos, np.arange(n))
        self._guard.asked(plan)
        return plan

    def tell(self, feedback: Feedback) -> None:
        plan = self._guard.check_tell()
        if not isinstance(feedback, Feedback):
            raise ShapeError(f"{type(self).__name__}.tell: expected a Feedback, got {type(feedback).__name__}")
        if not same_plan(plan, feedback.plan):
            raise self._guard.mismatch("plan", plan.positions_m.tolist(), feedback.plan.positions_m.tolist())
        self._guard.told()
        self.rollouts += 1
        k = self._g + 1
        reward = float(feedback.rewards[k])
        held = bool(feedback.holding[k]) and not feedback.object_lost
        if self._state == "prior":
            self._r0 = reward
            if held:
                self._grasp_solved(feedback)
            else:
                self._search = self._grasp_search(reward)
                self._state = "grasp"
        elif self._state == "grasp":
            self._search.observe(reward)
            if held:
                self._grasp_solved(feedback)
        else:
            assert self._task is not None
            self._task.observe(self._task_values(feedback)[k:], feedback.object_error_m[k:])
            self._drops = 0 if held else self._drops + 1
            if self._task.solved:
                self._finish(feedback.plan)
            elif self.regrasp_after and self._drops >= self.regrasp_after:
                self._regrasp()

    def _grasp_solved(self, feedback: Feedback) -> None:
        """Fix omega*_grasp, start the task search and learn from what this rollout already showed of the task."""
        plan = feedback.plan
        self._grasp_point = plan.positions_m[self._g].copy()
        n, k = self._prior.shape[0], self._g + 1
        task_rows = np.arange(k, n)
        prior_x = self._prior[task_rows]
        ws = self.problem.workspace
        x0 = self._corrected_start(feedback, task_rows, prior_x) if self.correct_start else prior_x
        boxes = [Box(lower=p - self.task_delta_m, upper=p + self.task_delta_m).intersect(ws) for p in x0]
        self._task = TaskSearch(
            x0_m=x0,
            boxes=boxes,
            make_optimizer=lambda b, x: self._optimizer(self.task_optimizer, self.task_optimizer_params, b, x),
            freeze_m=self.freeze_m,
        )
        m = len(plan)
        covered = task_rows < m
        pos = np.zeros((task_rows.size, 3))
        rew = np.zeros(task_rows.size)
        err = np.full(task_rows.size, np.inf)
        pos[covered] = plan.positions_m[task_rows[covered]]
        rew[covered] = self._task_values(feedback)[task_rows[covered]]
        err[covered] = feedback.object_error_m[task_rows[covered]]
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
        At a held row this is the hand moved back by the object's miss; at a release, and at rows the grasp
        rollout never visited (everything after row g+1), it is the held offset carried forward: the prior's
        point, off by the full prior noise, is a worse start. Rows the rollout already brought under
        ``freeze_m`` keep the prior's point, and so does every row when the object was never seen held.
        """
        hand = np.asarray(feedback.rollout.ee_positions_m)
        obj = np.asarray(feedback.rollout.object_positions_m)
        demo = np.asarray(self.problem.subtask.prior.obj.positions_m)
        held = np.asarray(feedback.holding, dtype=bool) & (not feedback.object_lost)
        m = len(feedback.plan)
        x0 = prior_x.copy()
        for j, row in enumerate(task_rows):
            if row < m and feedback.object_error_m[row] < self.freeze_m:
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
