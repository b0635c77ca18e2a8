"""The stepping loop: straight Cartesian moves under IK, holds, guarded descents, and the frames taken on the way.

Kept lean because it is the hot path of every rollout: the path is interpolated with numpy up front, IK runs once
per ``ik_every_steps`` block (aimed at where the path is at the block's end, so the arm leads rather than lags), and
contacts are queried only during guarded descents (docs/decisions.md#sim.ik_block_target).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from viewil_sim.config import TIME_STEP_S
from viewil_sim.panda import PandaArm

__all__ = ["Driver", "segment_steps"]

#: a guarded descent keeps watching the contact force this many blocks after its path ends, because the arm still
#: lags (docs/decisions.md#sim.guard_force_n)
_GUARD_SETTLE_BLOCKS = 3
#: closing fingers count as settled below this joint speed, m/s, for two checks in a row
_FINGERS_STILL_MPS = 1e-3


def segment_steps(distance_m: float, speed_mps: float, max_s: float) -> int:
    """Physics steps for a straight segment at the speed limit, at most ``max_s`` seconds (0 for no motion)."""
    if distance_m <= 1e-9:
        return 0
    return max(1, math.ceil(min(distance_m / speed_mps, max_s) / TIME_STEP_S))


class Driver:
    """Steps one world and counts the steps. ``on_frame`` (if set) is called every ``frame_every`` steps."""

    def __init__(self, client: Any, arm: PandaArm, *, every: int, speed_mps: float, max_segment_s: float) -> None:
        self.client = client
        self.arm = arm
        self.every = every
        self.speed_mps = speed_mps
        self.max_segment_s = max_segment_s
        self.steps = 0
        self.on_frame: Callable[[], None] | None = None
        self.frame_every = 0

    def step(self, n: int) -> None:
        """Advance the physics ``n`` steps (taking frames when asked to)."""
        step = self.client.stepSimulation
        if self.on_frame is None:
            for _ in range(n):
                step()
            self.steps += n
            return
        for _ in range(n):
            step()
            self.steps += 1
            if self.steps % self.frame_every == 0:
                self.on_frame()

    def _blocks(self, start: np.ndarray, end: np.ndarray, n: int) -> tuple[list[list[float]], list[int]]:
        """IK targets (the path point at each block's end) and each block's length in steps, for an n-step path."""
        ends = np.minimum(np.arange(1, -(-n // self.every) + 1) * self.every, n)
        frac = ends / n
        targets = (start[None, :] + frac[:, None] * (end - start)[None, :]).tolist()
        lengths = np.diff(np.concatenate([[0], ends])).tolist()
        return targets, lengths

    def move(self, start: np.ndarray, end: np.ndarray, *, n_steps: int | None = None) -> None:
        """Straight line from ``start`` to ``end`` (3,) at constant speed (the speed limit unless ``n_steps``)."""
        n = n_steps if n_steps is not None else self.steps_for(start, end)
        if n == 0:
            return
        targets, lengths = self._blocks(start, end, n)
        go = self.arm.go_toward
        for target, k in zip(targets, lengths, strict=True):
            go(target)
            self.step(k)

    def steps_for(self, start: np.ndarray, end: np.ndarray) -> int:
        return segment_steps(float(np.linalg.norm(end - start)), self.speed_mps, self.max_segment_s)

    def hold(self, target: np.ndarray, seconds: float) -> None:
        """Keep the hand at ``target`` for ``seconds``, re-solving IK each block (it keeps converging)."""
        n = round(seconds / TIME_STEP_S)
        target_list = target.tolist()
        go = self.arm.go_toward
        done = 0
        while done < n:
            k = min(self.every, n - done)
            go(target_list)
            self.step(k)
            done += k

    def close_fingers(self, *, max_s: float, min_s: float) -> None:
        """Step with the arm's joint targets unchanged while the (already commanded) fingers close: until both have
        stopped (on the object, or at their stop) for two checks ``every`` steps apart, after at least ``min_s``, or
        for ``max_s`` at most. A position-controlled finger that has stopped against the object already presses
        with its full force, so waiting longer only costs steps (a gripper reports "grasp done" the same way;
        docs/decisions.md#sim.close_s).
        """
        n_max, n_min = round(max_s / TIME_STEP_S), round(min_s / TIME_STEP_S)
        done, still = 0, 0
        while done < n_max:
            k = min(self.every, n_max - done)
            self.step(k)
            done += k
            still = still + 1 if self.arm.finger_speed_mps() < _FINGERS_STILL_MPS else 0
            if done >= n_min and still >= 2:
                return

    def descend(self, start: np.ndarray, end: np.ndarray, *, body: int, guard_n: float) -> bool:
        """A guarded straight descent: stop (freeze the arm) as soon as the robot-``body`` contact normal force
        exceeds ``guard_n``, checked every step while moving and for a few blocks after. True if it stopped early.
        """
        n = self.steps_for(start, end)
        targets, lengths = self._blocks(start, end, n) if n else ([], [])
        settle = [end.tolist()] * _GUARD_SETTLE_BLOCKS
        force = self.arm.contact_force
        step = self.client.stepSimulation
        go = self.arm.go_toward
        for target, k in zip(targets + settle, lengths + [self.every] * _GUARD_SETTLE_BLOCKS, strict=True):
            go(target)
            for _ in range(k):
                if self.on_frame is not None:
                    self.step(1)
                else:
                    step()
                    self.steps += 1
                if force(body) > guard_n:
                    self.arm.freeze()
                    return True
        return False
