"""Physical success of a rollout, judged from the object's state alone (never from the reward)."""

from __future__ import annotations

import numpy as np

from view_core.model import RolloutResult, TaskSpec

__all__ = ["judge", "TABLE_TOLERANCE_M"]

#: the object counts as "on the table" when it ends within this height of where it started
TABLE_TOLERANCE_M = 0.02


def judge(task: TaskSpec, rollout: RolloutResult) -> tuple[bool, str]:
    """(success, reason). pick: raised >= lift_m and held at the end; push: on the table, upright, final xy within
    tolerance of the goal; move: the same as push and released.
    """
    if rollout.object_lost:
        return False, "object lost (left the workspace)"
    start, final = rollout.object_start_m, rollout.object_final_m
    rise = float(final[2] - start[2])
    xy_err = float(np.linalg.norm(final[:2] - task.goal_m[:2]))
    if task.kind == "pick":
        held = bool(rollout.holding[-1])
        if not held:
            return False, "not holding the object at the end"
        if rise < task.lift_m:
            return False, f"object raised {rise * 100:.1f} cm < {task.lift_m * 100:.0f} cm"
        return True, f"object raised {rise * 100:.1f} cm and held"
    on_table = abs(rise) <= TABLE_TOLERANCE_M
    if not on_table:
        return False, f"object not on the table (height change {rise * 100:.1f} cm)"
    if not rollout.object_upright:
        return False, "object not upright"
    if xy_err > task.tolerance_m:
        return False, f"object {xy_err * 100:.1f} cm from the goal > {task.tolerance_m * 100:.0f} cm"
    if task.kind == "move" and bool(rollout.holding[-1]):
        return False, "object placed but not released"
    return True, f"object {xy_err * 100:.1f} cm from the goal, upright"
