"""Rollout and optimizer timings (pytest-benchmark): ``.venv/bin/python -m pytest benchmarks``.

Compare ratios measured in one run (rollout vs bare physics for the same steps): the machines are shared and noisy.
"""

import itertools

import numpy as np
import pytest

from view_core.model import Box, Plan
from view_core.registry import Registry


@pytest.fixture(scope="module")
def world():
    w = Registry().create("robots", "pybullet-panda")
    w.connect()
    yield w
    w.close()


def demo_plan(world, task):
    rng = np.random.default_rng(0)
    scene = world.sample_scene(task, rng)
    world.reset(scene=scene)
    demo = world.demonstrate(task, scene, rng)
    keys = demo.keyframes
    plan = Plan(positions_m=demo.true_waypoints_m, gripper=demo.prior.hand.gripper[keys], index=np.arange(len(keys)))
    return scene, plan


@pytest.mark.parametrize("task", ["pick", "push", "move"])
def test_rollout(benchmark, world, task):
    scene, plan = demo_plan(world, task)
    repeats = itertools.count()

    def run():
        # each repeat 1 um further along x, so none resumes an earlier one's snapshot (viewil_sim.prefix)
        shift = [next(repeats) * 1e-6, 0.0, 0.0]
        world.reset(scene=scene)
        return world.execute(Plan(positions_m=plan.positions_m + shift, gripper=plan.gripper, index=plan.index))

    res = benchmark(run)
    benchmark.extra_info["sim_steps"] = res.sim_steps


@pytest.mark.parametrize("steps", [588, 855])
def test_bare_physics(benchmark, world, steps):
    scene, _ = demo_plan(world, "pick")
    world.reset(scene=scene)
    benchmark(world.time_bare_physics, steps)


def test_bo_ask_tell_3d(benchmark):
    reg = Registry()
    rng = np.random.default_rng(0)

    def run():
        opt = reg.create("optimizers", "bo", Box(lower=[0, 0, 0], upper=[1, 1, 1]), seed=0)
        for _ in range(15):
            x = opt.ask()
            opt.tell(x, -float(np.sum((x - 0.3) ** 2)) + 0.01 * rng.normal())

    benchmark.pedantic(run, rounds=3, iterations=1)
