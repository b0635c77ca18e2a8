"""The task-phase search (paper section 4.3, Algorithm 4): one optimizer per task waypoint, in parallel.

Rewards are per waypoint (the object's distance to the demonstration there), so each task row has its own
optimizer, told only its own row's value (its reward, or minus its object error). A row freezes once its object
error is under ``freeze_m``: its optimizer stops and the point that got there is kept. The error is the distance the
optimizers drive down: the 3-D object error, or, for optimizers of a pixel reward, that reward's distance in metres
of the object's least visible motion (``reward_distance_m``; docs/decisions.md#split.done_on); where the
demonstrated object rests, the explorer folds in its height miss (``Feedback.done_errors_m``). A frozen row whose
error rises again (another row moved the object, or the physics varied) thaws and its optimizer resumes
(docs/decisions.md#task.freeze_thaw). The search is solved when one rollout has its last row under ``freeze_m``: the
task's outcome, where the object ends, matches the demonstration's (Algorithm 4's "while task is not successful";
the paper's simulations judge a task by it). The plan it returns is the rollout's own, never a stitch of rows from
different rollouts (docs/decisions.md#task.full_plan_success).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from view_core.asktell import AskTell
from view_core.errors import AskTellOrderError, ShapeError
from view_core.interfaces import Optimizer
from view_core.model import Box, Feedback

__all__ = ["TaskSearch", "reward_distance_m"]


def reward_distance_m(feedback: Feedback) -> np.ndarray | None:
    """(M,) a pixel reward's distance per row in metres: |reward| times the object's least visible motion per pixel
    there, as the camera observer recorded it (``RolloutResult.object_m_per_px``); None when the rollout carries no
    such scale.
    """
    scale = feedback.rollout.object_m_per_px
    m = len(feedback.plan)
    if scale is None or scale.shape[0] < m:
        return None
    # the rollout is the whole plan, earlier subtasks' rows first: this subtask's rows are its last m
    return np.abs(np.asarray(feedback.rewards, dtype=np.float64)) * scale[-m:]


class TaskSearch(AskTell):
    """Parallel per-row search over task waypoints.

    x0_m: (R, 3) each row's start point, metres (the prior's waypoint, or the explorer's corrected start), inside
    ``boxes[i]``; ``make_optimizer(box, x0)`` creates each row's optimizer (through the registry, so any optimizer
    plugin fits); freeze_m: the object error under which a row freezes, metres.
    """

    def __init__(
        self,
        *,
        x0_m: np.ndarray,
        boxes: Sequence[Box],
        make_optimizer: Callable[[Box, np.ndarray], Optimizer],
        freeze_m: float,
    ) -> None:
        x0 = np.asarray(x0_m, dtype=np.float64)
        if x0.ndim != 2 or x0.shape[1] != 3 or x0.shape[0] != len(boxes) or x0.shape[0] == 0:
            raise ShapeError(f"TaskSearch.x0_m: expected ({len(boxes)}, 3) with one row per box, got {x0.shape}")
        self._opts = [make_optimizer(box, x) for box, x in zip(boxes, x0, strict=True)]
        self.boxes = list(boxes)
        self.freeze_m = float(freeze_m)
        self._pending: list[np.ndarray | None] = [None] * len(self._opts)
        self._frozen: list[np.ndarray | None] = [None] * len(self._opts)
        self.solved = False

    @property
    def n_rows(self) -> int:
        return len(self._opts)

    @property
    def frozen(self) -> np.ndarray:
        """(R,) bool: which rows are frozen now."""
        return np.array([f is not None for f in self._frozen])

    def ask(self) -> np.ndarray:
        """(R, 3) the next task waypoints: frozen rows keep their point, the others ask their optimizer."""
        self._begin_ask()
        out = np.empty((self.n_rows, 3))
        for i, opt in enumerate(self._opts):
            if self._frozen[i] is not None:
                out[i] = self._frozen[i]
                continue
            if self._pending[i] is None:
                self._pending[i] = np.asarray(opt.ask(), dtype=np.float64)
            out[i] = self._pending[i]
        return np.array(self._hold(out))

    def tell(self, rewards: np.ndarray, errors_m: np.ndarray) -> None:
        """Per-row rewards (R,) and object errors (R,) metres, for the points the pending ask returned."""
        positions = self._take_told()
        self._update(np.ones(self.n_rows, dtype=bool), positions, rewards, errors_m)

    def prefeed(self, covered: np.ndarray, positions_m: np.ndarray, rewards: np.ndarray, errors_m: np.ndarray) -> None:
        """Learn from a rollout that ran before the task phase began (the grasp-success rollout).

        covered: (R,) bool, rows that rollout visited at ``positions_m`` (R, 3) metres. Each covered row's optimizer
        is asked once; when the answer is the point that rollout visited, it is told the observed reward at once, and
        any other answer is kept as that row's next point. Solved when the last row was told so and is under
        ``freeze_m``.
        """
        if self.pending is not None:
            raise AskTellOrderError("TaskSearch: prefeed() while an ask() is pending")
        cov = np.asarray(covered, dtype=bool)
        for i in np.flatnonzero(cov):
            if self._frozen[i] is not None:
                continue  # a frozen row asks nothing; the observation only re-checks its freeze
            pending = self._pending[i]
            if pending is None:
                pending = self._pending[i] = np.asarray(self._opts[i].ask(), dtype=np.float64)
            if not np.allclose(pending, positions_m[i], rtol=0, atol=1e-9):
                cov[i] = False
        self._update(cov, np.asarray(positions_m, dtype=np.float64), rewards, errors_m)

    def _update(self, rows: np.ndarray, positions: np.ndarray, rewards: np.ndarray, errors_m: np.ndarray) -> None:
        r = np.asarray(rewards, dtype=np.float64).reshape(-1)
        e = np.asarray(errors_m, dtype=np.float64).reshape(-1)
        if r.shape != (self.n_rows,) or e.shape != (self.n_rows,):
            raise ShapeError(f"TaskSearch: expected {self.n_rows} rewards and errors, got {r.shape} and {e.shape}")
        for i in np.flatnonzero(rows):
            pending = self._pending[i]
            if pending is not None:
                self._opts[i].tell(pending, float(r[i]))
                self._pending[i] = None
            self._frozen[i] = positions[i].copy() if e[i] < self.freeze_m else None
        # the last row is where the object ends: the task's outcome (docs/decisions.md#task.full_plan_success)
        self.solved = bool(rows[-1] and e[-1] < self.freeze_m)
