"""Scripted ("teleoperated") demonstrations, executed physically by the same arm and recorded at ``demo_hz``.

Each script is a few commanded waypoints visited in straight lines at one constant speed, so the hand path is
piecewise linear in space *and* time and SQUISH-E's time-synchronised distance finds exactly the script's waypoints
(docs/decisions.md#demo.script_shape):

- pick: start -> grasp -> lifted 15 cm;
- push: start -> grasp -> the held cup slid over the table to a goal 10-20 cm away, the hand rising ``PUSH_RISE_M``
  on the way, so the cup starts the slide on the table and is unloaded over it: dragged under load, the friction at
  its base swings it about the pinch axis and tips it (docs/decisions.md#demo.push_rise_m);
- move: start -> grasp -> apex (15 cm up, halfway to the goal) -> place at a goal 15-30 cm away, released.

The start hovers behind the cup (same y, so the open fingers straddle it all the way down, 5-10 cm nearer the robot,
30-38 cm up), its fingers pre-shaped to ``PRESHAPE_CLEARANCE_M`` outside the cup on each side, as an operator would
(docs/decisions.md#demo.start_pose); the grasp point is the cup's centre raised by ``grasp_height_m`` (the palm clears
the rim). ``demo_samples`` samples are shared among the segments in proportion to their lengths (at least
``MIN_INTERVALS`` each), so the hand moves at one speed throughout.

Timing around the grasp, on the physics grid (12 steps per sample at 20 Hz): the close command goes out one step
after sample g-1 and the commanded hand arrives ``ARRIVE_EARLY_STEPS`` (8) steps before sample g, so the fingers
touch the cup after the hand has stopped and just before sample g. Sample g is then the first contact frame, with
the gripper reading 1, and the lift starts right at it; the dwell is too short to make a corner of its own
(docs/decisions.md#demo.arrive_early_steps). At a release (move's last sample) the open command is issued at the
final sample itself: it reads gripper 0 while the fingers still touch, so the last contact frame is the final sample.
The recording ends there; unrecorded, the fingers open, the hand retreats ``retreat_height_m`` and the cup settles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from view_core.errors import ShapeError
from view_core.model import Box, Demonstration, ObjectTrack, Prior, Scene, TaskKind, TaskSpec, Trajectory
from viewil_sim.cup import TAG
from viewil_sim.stage import Stage

__all__ = ["Script", "make_script", "record", "CUP_REGION", "GOAL_REGION", "allocate_intervals"]

#: (x_lo, x_hi, y_lo, y_hi), metres: where scenes put the cup and where goals may lie. Inside the workspace with room
#: for the start behind the cup, and reachable top-down everywhere (docs/decisions.md#sim.cup_region)
CUP_REGION = (0.40, 0.60, -0.20, 0.20)
GOAL_REGION = (0.35, 0.65, -0.28, 0.28)
LIFT_M = 0.15
PUSH_DISTANCE_M = (0.10, 0.20)
MOVE_DISTANCE_M = (0.15, 0.30)
#: the place point sits this much above the grasp height, so the cup is set down rather than pressed into the table
PLACE_CLEARANCE_M = 0.003
#: the push ends this much above the grasp height, metres (docs/decisions.md#demo.push_rise_m)
PUSH_RISE_M = 0.005
START_BACK_M = (0.05, 0.10)
START_Z_M = (0.30, 0.38)
MIN_INTERVALS = 6
#: physics steps the hand waits at the grasp point while the fingers close, so the lift starts after the first contact
#: (docs/decisions.md#demo.arrive_early_steps)
ARRIVE_EARLY_STEPS = 8
#: the demonstrator pre-shapes the open fingers to this far outside the cup on each side, metres, so closing always
#: takes the same finger travel whatever the cup's radius; the grasp timing relies on it
#: (docs/decisions.md#demo.preshape_clearance_m)
PRESHAPE_CLEARANCE_M = 0.01
#: before recording the arm waits this long at the start so the first samples are at rest
PRE_ROLL_S = 0.3


@dataclass(frozen=True, kw_only=True)
class Script:
    """waypoints_m: (K, 3) commanded positions, metres; gripper: (K,) the command from each waypoint on."""

    task: TaskKind
    waypoints_m: np.ndarray
    gripper: np.ndarray


def _in_region(xy: np.ndarray, region: tuple[float, float, float, float]) -> bool:
    return region[0] <= xy[0] <= region[1] and region[2] <= xy[1] <= region[3]


def _goal(cup_xy: np.ndarray, distance_m: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    for _ in range(1000):
        d = rng.uniform(*distance_m)
        a = rng.uniform(0.0, 2.0 * math.pi)
        xy = cup_xy + d * np.array([math.cos(a), math.sin(a)])
        if _in_region(xy, GOAL_REGION):
            return xy
    raise ShapeError(f"no goal {distance_m} m from the cup at {cup_xy.tolist()} lies in the goal region {GOAL_REGION}")


def make_script(
    task: TaskKind, cup_m: np.ndarray, *, grasp_z_m: float, workspace: Box, rng: np.random.Generator
) -> Script:
    """The script for ``task`` with the cup's centre at ``cup_m`` (3,); goals and the start drawn from ``rng``.

    Its waypoints are clipped into ``workspace``, so they are valid plan targets even for a cup at the region's edge.
    """
    cup_xy = np.asarray(cup_m, dtype=np.float64)[:2]
    start = np.array([cup_xy[0] - rng.uniform(*START_BACK_M), cup_xy[1], rng.uniform(*START_Z_M)])
    grasp = np.array([cup_xy[0], cup_xy[1], grasp_z_m])
    if task == "pick":
        lifted = grasp + np.array([0.0, 0.0, LIFT_M])
        return Script(
            task=task,
            waypoints_m=workspace.clip(np.array([start, grasp, lifted])),
            gripper=np.array([0.0, 1.0, 1.0]),
        )
    if task == "push":
        goal_xy = _goal(cup_xy, PUSH_DISTANCE_M, rng)
        end = np.array([goal_xy[0], goal_xy[1], grasp_z_m + PUSH_RISE_M])
        return Script(
            task=task,
            waypoints_m=workspace.clip(np.array([start, grasp, end])),
            gripper=np.array([0.0, 1.0, 1.0]),
        )
    if task == "move":
        goal_xy = _goal(cup_xy, MOVE_DISTANCE_M, rng)
        mid = (cup_xy + goal_xy) / 2.0
        apex = np.array([mid[0], mid[1], grasp_z_m + LIFT_M])
        place = np.array([goal_xy[0], goal_xy[1], grasp_z_m + PLACE_CLEARANCE_M])
        return Script(
            task=task,
            waypoints_m=workspace.clip(np.array([start, grasp, apex, place])),
            gripper=np.array([0.0, 1.0, 1.0, 0.0]),
        )
    raise ShapeError(f"demonstrate: task must be one of pick, push, move; got {task!r}")


def allocate_intervals(lengths_m: np.ndarray, total: int, minimum: int = MIN_INTERVALS) -> np.ndarray:
    """Sample intervals per segment: ``minimum`` each, the rest in proportion to length (largest remainder)."""
    lengths = np.asarray(lengths_m, dtype=np.float64)
    k = lengths.shape[0]
    spare = total - minimum * k
    if spare < 0:
        raise ShapeError(f"demo_samples: {total + 1} samples cannot give {k} segments {minimum} intervals each")
    share = spare * lengths / lengths.sum()
    out = np.floor(share).astype(np.int64)
    order = np.argsort(-(share - out), kind="stable")
    out[order[: spare - int(out.sum())]] += 1
    return out + minimum


def record(stage: Stage, script: Script, scene: Scene) -> Demonstration:
    """Execute ``script`` from the stage's freshly reset state and record it (see the module docstring)."""
    cfg, arm, drv, client = stage.cfg, stage.arm, stage.driver, stage.client
    assert stage.cup is not None, "Stage.place() loads the cup"
    per = cfg.demo_steps_per_sample
    every = cfg.ik_every_steps
    way = script.waypoints_m
    n_samples = cfg.demo_samples
    intervals = allocate_intervals(np.linalg.norm(np.diff(way, axis=0), axis=1), n_samples - 1)
    keyframes = np.concatenate([[0], np.cumsum(intervals)]).astype(np.int64)
    prev = np.concatenate([[0.0], script.gripper[:-1]])
    # breakpoints of the commanded path, in physics steps: each waypoint is reached at its sample, except that the
    # hand reaches a grasp a few steps early and waits there while the fingers close
    knots_t: list[float] = []
    knots_p: list[np.ndarray] = []
    events: dict[int, bool] = {}
    for k, (idx, g) in enumerate(zip(keyframes.tolist(), script.gripper.tolist(), strict=True)):
        closes = g >= 0.5 and prev[k] < 0.5
        opens = g < 0.5 and prev[k] >= 0.5
        if closes:
            if k == 0:
                raise ShapeError("demo scripts start with the gripper open")
            knots_t.append(idx * per - ARRIVE_EARLY_STEPS)
            knots_p.append(way[k])
            events[(idx - 1) * per + 1] = True
        elif opens:
            events[idx * per] = False
        knots_t.append(idx * per)
        knots_p.append(way[k])
    total = int(keyframes[-1]) * per
    kt = np.asarray(knots_t)
    kp = np.asarray(knots_p)
    block_ends = np.minimum(np.arange(every, total + every, every), total)
    targets = np.stack([np.interp(block_ends, kt, kp[:, a]) for a in range(3)], axis=1).tolist()

    # unrecorded: from home to the start, then a pause (pre-shaping the fingers) so the recording starts at rest
    drv.move(arm.ee_position(), way[0])
    arm.set_gripper(closed=False, opening_m=cfg.cup_radius_m + PRESHAPE_CLEARANCE_M)
    drv.hold(way[0], PRE_ROLL_S)

    hand = np.zeros((n_samples, 3))
    obj = np.zeros((n_samples, 3))
    contact = np.zeros(n_samples, dtype=bool)
    gripper = np.zeros(n_samples)
    command = 0.0
    step = client.stepSimulation
    cup = stage.cup
    for s in range(total + 1):
        if s in events:
            arm.set_gripper(closed=events[s])
            command = 1.0 if events[s] else 0.0
        if s % per == 0:
            i = s // per
            hand[i] = arm.ee_position()
            obj[i] = stage.cup_state().position_m
            contact[i] = arm.touching(cup)
            gripper[i] = command
        if s == total:
            break
        if s % every == 0:
            arm.go_toward(targets[s // every])
        step()

    # unrecorded: finish the task the way the plan executor would
    end = way[-1]
    if script.gripper[-1] < 0.5 and bool(np.any(script.gripper >= 0.5)):
        drv.hold(end, cfg.open_s)
        up = end + np.array([0.0, 0.0, cfg.retreat_height_m])
        drv.move(end, up)
        end = up
    drv.hold(end, cfg.settle_s)

    times = np.arange(n_samples) / cfg.demo_hz
    cam = stage.rig.camera
    prior = Prior(
        hand=Trajectory(times_s=times, positions_m=hand, contact=contact, gripper=gripper),
        obj=ObjectTrack(tag=TAG, times_s=times, positions_m=obj, pixels=cam.project(obj)),
    )
    return Demonstration(
        prior=prior,
        task=TaskSpec(kind=script.task, goal_m=obj[-1]),
        scene=scene,
        keyframes=keyframes,
        true_waypoints_m=way,
        camera=cam,
    )
