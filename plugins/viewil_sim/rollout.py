"""Executing a ``Plan``: how each waypoint is visited and what is recorded on arrival.

From wherever the hand is (home after a reset), for each waypoint i, clipped into the workspace:
- the gripper goes open -> closed at i (a grasp): straight to a pre-grasp ``pregrasp_height_m`` above it, a guarded
  vertical descent (stops when the robot-cup contact force exceeds ``guard_force_n``), close with the arm frozen where
  it stopped (until the fingers stop, within ``close_min_s`` to ``close_s``);
- it goes closed -> open at i (a release): straight to it (with ``place_before_release``, then straight down to the
  carry floor below, so the cup is set down rather than dropped), open for ``open_s``, retreat straight up
  ``retreat_height_m`` so the fingers do not drag the cup, and hold still ``settle_s``;
- otherwise straight to it.

While the fingers hold the cup, no target takes the hand below the carry floor, where the cup clears the table by
``carry_clearance_m`` (the grasp's hand height minus how far the cup then stood above its resting height, plus the
clearance): pressing a held cup into the table only squeezes it out of the fingers, so a noisy waypoint below the
table carries the cup just over the table top, and a release there sets it down
(docs/decisions.md#sim.carry_clearance_m). A hand leaving a grasp below that floor first rises straight to it, since
a cup dragged while pressed into the table tips (docs/decisions.md#sim.rise_to_carry_floor).

Straight moves run at ``speed_mps`` (at most ``max_segment_s`` each). Each waypoint is sampled on arrival, after its
gripper action: hand position, cup position and pixel, holding, the gripper's own sense that its closed fingers stopped
on something (``fingers_blocked``: they stay ``blocked_opening_m`` apart; a real gripper's object detection) and the
camera's RGB-D view when asked for. A release is sampled after the retreat and the settle, so a cup that tips once
the fingers leave it shows in the sample (docs/decisions.md#sim.settle_s). The last waypoint is sampled after the
hand has held still there for ``settle_s`` (a release's settle already did), so its sample is where the cup comes
to rest, not where it still swings in the hand (docs/decisions.md#sim.settle_last_row); the final cup state is read
then.

Each row boundary but the last drops the cup's and the other objects' contact pairs. Where a plan leaves the first
rows an earlier plan of the same scene ran, the world is snapshotted; a later plan with those first rows resumes from
the snapshot instead of stepping through them again, with the same result bit for bit (``viewil_sim.prefix``,
docs/decisions.md#sim.prefix_snapshots). Only a plan run from the state a reset left does either; a video
(``render``) steps every row.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from view_core.errors import ShapeError
from view_core.model import Box, Plan, RolloutResult
from viewil_sim.config import TIME_STEP_S
from viewil_sim.prefix import RowsDone, prefix_keys
from viewil_sim.stage import UPRIGHT_DEG, Stage

__all__ = ["execute_plan"]


def _view_rows(waypoint_frames: bool | Sequence[int], n: int) -> frozenset[int] | None:
    """The rows to view: None for none, every row for True, else the rows listed (checked against the plan)."""
    if waypoint_frames is False:
        return None
    if waypoint_frames is True:
        return frozenset(range(n))
    rows = frozenset(int(i) for i in waypoint_frames)
    if any(not 0 <= i < n for i in rows):
        raise ShapeError(f"execute: waypoint_frames rows must lie in [0, {n}), got {sorted(rows)}")
    return rows


def _stack(arrays: list[np.ndarray], empty: tuple[int, ...], dtype: type) -> np.ndarray:
    return np.stack(arrays) if arrays else np.zeros(empty, dtype=dtype)


def execute_plan(
    stage: Stage, plan: Plan, workspace: Box, *, render: bool = False, waypoint_frames: bool | Sequence[int] = False
) -> RolloutResult:
    """Run ``plan`` on ``stage`` from its current state; see the module docstring for the semantics.

    waypoint_frames: also render the camera's RGB-D view with each waypoint's sample (True), or with those of the rows
    it lists (what a camera-based reward and grasp signal read), and check each grasp: once the fingers have closed the
    hand rises ``grasp_check_m`` before the grasp row's sample, so the view shows whether the cup came with it (the next
    row starts from there).
    """
    cfg, arm, drv = stage.cfg, stage.arm, stage.driver
    assert stage.cup is not None, "Stage.place() loads the cup"
    frames: list[np.ndarray] = []
    if render:
        drv.frame_every = max(1, round(1.0 / (cfg.render_hz * TIME_STEP_S)))
        drv.on_frame = lambda: frames.append(stage.render()[0])
        frames.append(stage.render()[0])
    view_rows = _view_rows(waypoint_frames, len(plan))
    steps0 = drv.steps
    try:
        start = stage.cup_state().position_m
        raw = plan.positions_m
        targets = workspace.clip(raw)
        clipped = np.any(targets != raw, axis=1)
        top_z = float(workspace.upper[2])
        n = len(plan)
        ee = np.zeros((n, 3))
        obj = np.zeros((n, 3))
        holding = np.zeros(n, dtype=bool)
        blocked = np.zeros(n, dtype=bool)
        views: list[tuple[np.ndarray, np.ndarray]] = []
        guard_stops: list[int] = []
        lost = False
        here = arm.ee_position()
        carry_floor_z = -np.inf
        first = resumed_steps = 0
        keys: list[bytes] = []
        if not render and steps0 == 0:  # a rollout from the state a reset left (every snapshot is of one)
            viewed = np.array([view_rows is not None and i in view_rows for i in range(n)])
            keys = prefix_keys(
                raw,
                plan.gripper,
                viewed,
                grasp_check=view_rows is not None and cfg.grasp_check_m > 0,
                workspace=np.concatenate([workspace.lower, workspace.upper]).astype(np.float64).tobytes(),
            )
            hit = stage.prefixes.longest(keys)
            if hit is not None:
                state_id, done = hit
                stage.prefixes.restore(state_id)
                arm.recommand(done.command)
                first = done.rows
                here, carry_floor_z, lost = done.here_m.copy(), done.carry_floor_z_m, done.lost
                ee[:first], obj[:first], holding[:first], blocked[:first] = (
                    done.ee_m,
                    done.object_m,
                    done.holding,
                    done.blocked,
                )
                views = list(done.views)
                guard_stops = list(done.guard_stops)
                drv.steps = steps0 + done.steps
                resumed_steps = done.steps
        for i in range(first, n):
            target = targets[i]
            if arm.closed and target[2] < carry_floor_z:
                target = target.copy()
                target[2] = carry_floor_z
            closes = plan.gripper[i] >= 0.5 and not arm.closed
            opens = plan.gripper[i] < 0.5 and arm.closed
            if closes:
                above = target.copy()
                above[2] = min(target[2] + cfg.pregrasp_height_m, top_z)
                drv.move(here, above)
                if drv.descend(above, target, body=stage.cup, guard_n=cfg.guard_force_n):
                    guard_stops.append(i)
                # close with the arm held where it stopped: creeping on under IK would press the cup into the table
                # (docs/decisions.md#sim.freeze_while_closing)
                arm.freeze()
                arm.set_gripper(closed=True)
                drv.close_fingers(max_s=cfg.close_s, min_s=cfg.close_min_s)
                here = arm.ee_position()
                rise = float(stage.cup_state().position_m[2]) - cfg.cup_rest_z_m
                carry_floor_z = float(here[2]) - max(0.0, rise) + cfg.carry_clearance_m
                if view_rows is not None and cfg.grasp_check_m > 0:
                    # the grasp check a camera needs: lift, so the view shows whether the cup came with the hand
                    up = here.copy()
                    up[2] = min(here[2] + cfg.grasp_check_m, top_z)
                    drv.move(here, up)
                    here = up
            else:
                if arm.closed and here[2] < carry_floor_z:
                    # leave the table straight up before moving on: a cup dragged while the grasp still presses it
                    # down swings about the pinch axis
                    up = here.copy()
                    up[2] = carry_floor_z
                    drv.move(here, up)
                    here = up
                drv.move(here, target)
                here = target
                if opens and cfg.place_before_release and np.isfinite(carry_floor_z) and here[2] > carry_floor_z:
                    # set the cup down rather than drop it; a plan that starts closed has no floor to go to
                    # (docs/decisions.md#sim.place_before_release)
                    down = here.copy()
                    down[2] = carry_floor_z
                    drv.move(here, down)
                    here = down
                if opens:
                    arm.set_gripper(closed=False)
                    drv.hold(here, cfg.open_s)
            if opens:
                if cfg.retreat_height_m > 0:
                    up = here.copy()
                    up[2] = max(min(here[2] + cfg.retreat_height_m, top_z), here[2])
                    drv.move(here, up)
                    here = up
                drv.hold(here, cfg.settle_s)
            elif i == n - 1:
                drv.hold(here, cfg.settle_s)
            state = stage.cup_state()
            ee[i] = arm.ee_position()
            obj[i] = state.position_m
            holding[i] = stage.holding(state)
            blocked[i] = arm.closed and arm.finger_opening_m() >= cfg.blocked_opening_m
            lost = lost or stage.lost(state.position_m)
            if view_rows is not None and i in view_rows:
                views.append(stage.render())
            if i < n - 1:
                stage.prefixes.boundary()
                if keys and stage.prefixes.wanted(keys, i):
                    stage.prefixes.save(
                        keys[i],
                        RowsDone(
                            rows=i + 1,
                            here_m=np.array(here, dtype=np.float64),
                            carry_floor_z_m=float(carry_floor_z),
                            ee_m=ee[: i + 1].copy(),
                            object_m=obj[: i + 1].copy(),
                            holding=holding[: i + 1].copy(),
                            blocked=blocked[: i + 1].copy(),
                            views=tuple(views),
                            guard_stops=tuple(guard_stops),
                            lost=lost,
                            steps=drv.steps - steps0,
                            command=arm.commands(),
                        ),
                    )
        final = stage.cup_state()
        lost = lost or stage.lost(final.position_m)
    finally:
        drv.on_frame = None
    cam = stage.rig.camera
    cam_shape = (cam.height_px, cam.width_px)
    sim_steps = drv.steps - steps0
    return RolloutResult(
        ee_positions_m=ee,
        object_positions_m=obj,
        holding=holding,
        object_start_m=start,
        object_final_m=final.position_m,
        object_upright=final.tilt_deg <= UPRIGHT_DEG,
        object_lost=lost,
        fingers_blocked=blocked,
        object_pixels=cam.project(obj),
        sim_steps=sim_steps,
        duration_s=sim_steps * TIME_STEP_S,
        frames=np.stack(frames) if render else None,
        view_rows=None if view_rows is None else np.asarray(sorted(view_rows), dtype=np.int64),
        waypoint_rgb=None if view_rows is None else _stack([v[0] for v in views], (0, *cam_shape, 3), np.uint8),
        waypoint_depth_m=None if view_rows is None else _stack([v[1] for v in views], (0, *cam_shape), np.float32),
        info={
            "clipped": clipped.tolist(),
            "guard_stops": guard_stops,
            "final_tilt_deg": final.tilt_deg,
            "final_holding": stage.holding(final),
            "resumed_rows": first,
            "resumed_steps": resumed_steps,
        },
    )
