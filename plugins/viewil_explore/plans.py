"""Plans for one subtask: the prior replay, grasp-phase plans and full plans, all clipped into the workspace."""

from __future__ import annotations

import numpy as np

from view_core.interfaces import ExplorationProblem
from view_core.model import Plan

__all__ = ["prior_positions", "rows_plan"]


def prior_positions(problem: ExplorationProblem) -> np.ndarray:
    """(n, 3) the subtask prior's hand waypoints clipped into the workspace, metres: what a replay visits."""
    return problem.workspace.clip(np.asarray(problem.subtask.prior.hand.positions_m, dtype=np.float64))


def rows_plan(problem: ExplorationProblem, positions_m: np.ndarray, rows: np.ndarray) -> Plan:
    """A plan visiting ``positions_m`` (M, 3) for subtask ``rows`` (M,), with the prior's gripper command per row."""
    r = np.asarray(rows, dtype=np.int64)
    gripper = np.asarray(problem.subtask.prior.hand.gripper, dtype=np.float64)[r]
    return Plan(positions_m=problem.workspace.clip(np.asarray(positions_m, dtype=np.float64)), gripper=gripper, index=r)
