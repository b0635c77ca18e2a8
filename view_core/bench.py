"""``viewil bench``: rollout time against bare physics for the same steps, and whole-trial time.

The ratio matters more than the absolute numbers on a shared machine: it says how much of a rollout is control,
IK and Python overhead rather than physics.
"""

from __future__ import annotations

import platform
import statistics
import time
from typing import Any

import numpy as np

from view_core.config import LearnConfig
from view_core.errors import ShapeError
from view_core.interfaces import Demonstrator, Robot
from view_core.learn import run_trial
from view_core.model import Plan, TaskKind
from view_core.registry import Registry

__all__ = ["run_bench", "print_table"]

TASKS: tuple[TaskKind, ...] = ("pick", "push", "move")


def run_bench(
    *, robot: str = "pybullet-panda", rollouts: int = 30, trials: int = 5, seed: int = 0
) -> list[dict[str, Any]]:
    """One row per task: median rollout wall time of the demonstration's own plan stepped through, bare-physics time
    for the same number of steps, their ratio, and the median wall time of ``trials`` learn trials at sigma = 0.15 m.
    """
    registry = Registry()
    world: Robot = registry.create("robots", robot)
    rows: list[dict[str, Any]] = []
    try:
        world.connect()
        if not isinstance(world, Demonstrator) or not hasattr(world, "time_bare_physics"):
            raise ShapeError(f"robot {robot!r} is not a simulated world with time_bare_physics(); cannot bench it")
        for task in TASKS:
            rng = np.random.default_rng(seed)
            scene = world.sample_scene(task, rng)
            world.reset(seed=seed, scene=scene)
            demo = world.demonstrate(task, scene, rng)
            plan = Plan(
                positions_m=demo.true_waypoints_m,
                gripper=demo.prior.hand.gripper[demo.keyframes],
                index=np.arange(len(demo.keyframes)),
            )
            times, steps = [], []
            for k in range(rollouts):
                # each repeat 1 um further along x: a world that resumes plans sharing first rows from a snapshot
                # (the simulated Panda does) must step this one through
                shifted = Plan(
                    positions_m=plan.positions_m + [k * 1e-6, 0.0, 0.0], gripper=plan.gripper, index=plan.index
                )
                world.reset(seed=seed, scene=scene)
                t0 = time.perf_counter()
                res = world.execute(shifted)
                times.append(time.perf_counter() - t0)
                steps.append(res.sim_steps)
            n_steps = int(statistics.median(steps))
            world.reset(seed=seed, scene=scene)
            bare = statistics.median(world.time_bare_physics(n_steps) for _ in range(5))
            trial_s = [
                run_trial(LearnConfig(task=task, robot=robot), seed + i, registry=registry, robot=world).wall_s
                for i in range(trials)
            ]
            rollout_s = statistics.median(times)
            rows.append(
                {
                    "task": task,
                    "rollout_ms": rollout_s * 1000,
                    "sim_steps": n_steps,
                    "bare_physics_ms": bare * 1000,
                    "ratio": rollout_s / bare if bare > 0 else float("nan"),
                    "trial_s_median": statistics.median(trial_s) if trial_s else float("nan"),
                    "trials": trials,
                    "machine": f"{platform.node()} {platform.machine()} {platform.processor() or ''}".strip(),
                }
            )
    finally:
        world.close()
    return rows


def print_table(rows: list[dict[str, Any]]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title="viewil bench (medians)")
    for col in ("task", "rollout ms", "sim steps", "bare physics ms", "ratio", "trial s"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(
            r["task"],
            f"{r['rollout_ms']:.1f}",
            str(r["sim_steps"]),
            f"{r['bare_physics_ms']:.1f}",
            f"{r['ratio']:.2f}",
            f"{r['trial_s_median']:.2f}",
        )
    Console().print(table)
