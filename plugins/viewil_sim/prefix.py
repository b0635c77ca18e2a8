"""Snapshots of a world part-way through a plan, so a later plan that starts with the same rows resumes there.

A rollout from a reset is a pure function of the scene and the plan (docs/decisions.md#sim.cup_reload), and the
explorers ask many plans that share their first rows: the replayed start, a kept grasp, the task rows already frozen.
Stepping the physics through them again was most of a campaign's time. Where a rollout's first rows are those of an
earlier rollout and it goes on differently, it saves pybullet's in-memory state; a later plan with the same first
rows restores the longest such snapshot and goes on from there with what the rollout loop carries (``RowsDone``).
Every row boundary drops the movable bodies' contact pairs, on every path, so a resumed rollout is the rollout
stepped through, bit for bit (tests/plugins/test_sim_prefix.py):
``RolloutResult.sim_steps`` still counts the whole rollout, ``info["resumed_rows"]`` and ``info["resumed_steps"]``
say what was resumed (docs/decisions.md#sim.prefix_snapshots).
"""

from __future__ import annotations

import hashlib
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
    """Key k-1 (k = 1..n-1) names the plan's first k rows: a BLAKE2b digest of their raw positions, gripper values,
    which of them are viewed, whether grasps are checked, and the workspace they are clipped into. The last row is
    never a prefix (it alone holds still before its sample).
    """
    h = hashlib.blake2b(workspace + (b"\x01" if grasp_check else b"\x00"), digest_size=16)
    pos = np.ascontiguousarray(positions_m, dtype=np.float64)
    grip = np.ascontiguousarray(gripper, dtype=np.float64)
    keys: list[bytes] = []
    for k in range(len(pos) - 1):
        h.update(pos[k].tobytes() + grip[k].tobytes() + (b"\x01" if viewed[k] else b"\x00"))
        keys.append(h.copy().digest())
    return keys


class PrefixCache:
    """One scene's snapshots, newest kept: at most ``capacity`` (each is one pybullet in-memory state).

    ``scene(key, movable)`` is called at every reset with what the reset loaded; a different scene, or a different
    set of bodies, drops every snapshot (a saved state restores only into a world of the same structure).

    A snapshot costs ~1.8 ms (about 27 physics steps), so a rollout saves only where a later one is likely to resume:
    after its first row, and after the last of its first rows that an earlier rollout also ran (``wanted``). Which
    rows are saved does not change the physics: every row boundary drops the movable bodies' contact pairs
    (``boundary``), and a restore does the same, so a rollout goes on alike whether it stepped, resumed, or saved.
    """

    def __init__(self, client: Any, capacity: int = 128) -> None:
        self.client = client
        self.capacity = capacity
        self._scene: object = None
        self.movable: tuple[int, ...] = ()
        self._entries: OrderedDict[bytes, tuple[int, RowsDone]] = OrderedDict()
        self._seen: set[bytes] = set()

    def __len__(self) -> int:
        return len(self._entries)

    def clear(self) -> None:
        """Drop every snapshot (and free pybullet's copies) and forget which prefixes ran."""
        for state_id, _ in self._entries.values():
            self.client.removeState(state_id)
        self._entries.clear()
        self._seen.clear()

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

    def boundary(self) -> None:
        """A row is done: drop every contact pair of the movable bodies (re-added with their default collision
        filter), as a restore does, so no rollout keeps warm starts across a row
        (docs/decisions.md#sim.prefix_snapshots).
        """
        for body in self.movable:
            self.client.setCollisionFilterGroupMask(body, -1, 1, -1)

    def wanted(self, keys: list[bytes], i: int) -> bool:
        """Whether to save the state after row ``i`` of the plan whose prefixes are ``keys``: it is not kept, and
        either it is the first row, or an earlier rollout ran these first i + 1 rows and none ran the next one with
        them (or it is the plan's last). Marks the prefix as run.
        """
        key = keys[i]
        seen = key in self._seen
        self._seen.add(key)
        if self.capacity <= 0 or key in self._entries:
            return False
        if not seen:
            return i == 0  # every explorer's rollouts start with the same row, its prior's start
        return i + 1 == len(keys) or keys[i + 1] not in self._seen

    def save(self, key: bytes, done: RowsDone) -> None:
        """Snapshot the world now as the state after ``done.rows`` rows."""
        self._entries[key] = (int(self.client.saveState()), done)
        while len(self._entries) > self.capacity:
            _, (old, _) = self._entries.popitem(last=False)
            self.client.removeState(old)

    def restore(self, state_id: int) -> None:
        """Restore a saved state, then drop the movable bodies' contact pairs as ``boundary`` does."""
        self.client.restoreState(stateId=state_id)
        self.boundary()
