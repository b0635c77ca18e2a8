"""Snapshots of a world part-way through a plan, so a later plan that starts with the same rows resumes there.

A rollout from a reset is a pure function of the scene and the plan (docs/decisions.md#sim.cup_reload), and the
explorers ask many plans that share their first rows: the replayed start, a kept grasp, the task rows already frozen.
Stepping the physics through them again was most of a campaign's time. After each row but the last, the rollout
saves pybullet's in-memory state and goes on from that state restored; a later plan with the same first rows
restores the longest such snapshot and goes on from there with what the rollout loop carries (``RowsDone``). Both
paths go on from a restore, so they are the same bit for bit (tests/plugins/test_sim_prefix.py):
``RolloutResult.sim_steps`` still counts the whole rollout, ``info["resumed_rows"]`` and ``info["resumed_steps"]``
say what was resumed (docs/decisions.md#sim.prefix_snapshots).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["ArmCommand", "PrefixCache", "RowsDone", "prefix_keys"]


@dataclass(frozen=True)
class ArmCommand:
    """The motor commands in force: the arm's seven joint targets, radians, and the fingers' (closed, opening_m).

    pybullet's saved state holds positions and velocities, not motor targets, so a resume re-issues these.
    """

    joints_rad: tuple[float, ...]
    closed: bool
    opening_m: float


@dataclass(frozen=True)
class RowsDone:
    """What the rollout loop carries past its first ``rows`` rows, besides the physics.

    ee_m / object_m: (rows, 3) samples, metres; holding / blocked: (rows,); views: the (rgb, depth) taken at those
    rows, in order; steps: physics steps from the plan's start to here.
    """

    rows: int
    here_m: np.ndarray
    carry_floor_z_m: float
    ee_m: np.ndarray
    object_m: np.ndarray
    holding: np.ndarray
    blocked: np.ndarray
    views: tuple[tuple[np.ndarray, np.ndarray], ...]
    guard_stops: tuple[int, ...]
    lost: bool
    steps: int
    command: ArmCommand


def prefix_keys(
    positions_m: np.ndarray, gripper: np.ndarray, viewed: np.ndarray, *, grasp_check: bool, workspace: bytes
) -> list[bytes]:
    """Key k (k = 1..n-1) names the plan's first k rows: their raw positions, gripper values, which of them are
    viewed, whether grasps are checked, and the workspace they are clipped into. The last row is never a prefix
    (it alone holds still before its sample).
    """
    head = workspace + (b"\x01" if grasp_check else b"\x00")
    keys: list[bytes] = []
    for k in range(1, len(positions_m)):
        keys.append(
            head
            + np.ascontiguousarray(positions_m[:k], dtype=np.float64).tobytes()
            + np.ascontiguousarray(gripper[:k], dtype=np.float64).tobytes()
            + np.ascontiguousarray(viewed[:k], dtype=np.bool_).tobytes()
        )
    return keys


class PrefixCache:
    """One scene's snapshots, newest kept: at most ``capacity`` (each is one pybullet in-memory state).

    ``scene(key, movable)`` is called at every reset with what the reset loaded; a different scene, or a different
    set of bodies, drops every snapshot (a saved state restores only into a world of the same structure). Capacity 0
    keeps none, but a rollout still goes on from a restore at each row, so its physics does not depend on it.
    """

    def __init__(self, client: Any, capacity: int = 128) -> None:
        self.client = client
        self.capacity = capacity
        self._scene: object = None
        self.movable: tuple[int, ...] = ()
        self._entries: OrderedDict[bytes, tuple[int, RowsDone]] = OrderedDict()

    def __len__(self) -> int:
        return len(self._entries)

    def clear(self) -> None:
        """Drop every snapshot (and free pybullet's copies)."""
        for state_id, _ in self._entries.values():
            self.client.removeState(state_id)
        self._entries.clear()

    def scene(self, key: object, movable: tuple[int, ...]) -> None:
        """The world was just reset to ``key``, with the bodies ``movable`` (the cup and the others) loaded afresh;
        keep the snapshots only if they are of the same scene.
        """
        self.movable = movable
        full = (key, movable, self.client.getNumBodies())
        if full != self._scene:
            self.clear()
            self._scene = full

    def longest(self, keys: list[bytes]) -> tuple[int, RowsDone] | None:
        """The snapshot of the longest prefix among ``keys`` (key k-1 names the first k rows), or None."""
        for key in reversed(keys):
            hit = self._entries.get(key)
            if hit is not None:
                self._entries.move_to_end(key)
                return hit
        return None

    def save(self, key: bytes, done: RowsDone) -> None:
        """Snapshot the world now as the state after ``done.rows`` rows, and carry on from that snapshot.

        Carrying on from the restored snapshot, not from the state that was saved, is what makes a resumed rollout
        the same as one stepped through: a restore keeps positions and velocities but not the solver's memory of the
        last step (the motors' applied torques), so both paths go on from a restore.
        """
        state_id = int(self.client.saveState())
        self.restore(state_id)
        if self.capacity <= 0 or key in self._entries:
            self.client.removeState(state_id)
            return
        self._entries[key] = (state_id, done)
        while len(self._entries) > self.capacity:
            _, (old, _) = self._entries.popitem(last=False)
            self.client.removeState(old)

    def restore(self, state_id: int) -> None:
        """Restore a saved state, then drop every contact pair of the movable bodies (re-added with their default
        collision filter), so neither path keeps warm starts (docs/decisions.md#sim.prefix_snapshots).
        """
        self.client.restoreState(stateId=state_id)
        for body in self.movable:
            self.client.setCollisionFilterGroupMask(body, -1, 1, -1)
