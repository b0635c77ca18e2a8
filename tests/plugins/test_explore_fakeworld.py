"""End-to-end runs of the explorers on the analytic fake world (explore_fakes): ~10-20 s, so marked slow.

The seeds are the first ten, fixed before looking at results; the report lists wider runs (30 seeds).
"""

import numpy as np
import pytest
from explore_fakes import random_world, run

from view_core.registry import Registry

SEEDS = range(10)
NOISE_M = 0.1  # per-axis prior noise: moderate (the paper sweeps 0.05-0.2 m)


def trial(task, seed, explorer="view", **params):
    rng = np.random.default_rng(1000 + seed)
    world = random_world(task, rng)
    problem = world.problem(noise_m=NOISE_M, object_noise_m=0.01, rng=rng)
    reg = Registry()
    ex = reg.create("explorers", explorer, problem, registry=reg, seed=seed, **params)
    out = run(ex, world, budget=100)
    if out["done"]:
        fb = world.feedback(ex.solution)
        assert fb.holding[2] and fb.object_error_m[-1] < ex.params.freeze_m  # a real success: where the object ends
    return out


def to_grasp(outs):
    return np.median([o["grasp_at"] if o["grasp_at"] is not None else 101 for o in outs])


@pytest.mark.slow
@pytest.mark.parametrize("task", ["pick", "move"])
def test_view_solves_the_fake_world_and_beats_random_search_to_the_grasp(task):
    # the search itself, without the object-first probe (which would find most grasps before the search runs):
    # object_first=False is the paper's default too, stated because it is the point of this comparison
    view = [trial(task, s, object_first=False) for s in SEEDS]
    done = [o["asks"] for o in view if o["done"]]
    assert len(done) >= 8  # measured (paper's defaults): pick 9/10, move 9/10
    assert np.median(done) < 60  # measured: pick 14, move 24
    # random search over the same box B with the same split and task phase (ours-bo with "random")
    rand = [trial(task, s, "ours-bo", grasp_optimizer="random", object_first=False) for s in SEEDS]
    assert to_grasp(view) < to_grasp(rand)  # measured medians: pick 3.5 vs 19.5, move 16 vs 19.5


@pytest.mark.slow
@pytest.mark.parametrize("task", ["pick", "move"])
def test_viewil_defaults_probe_the_object_first_and_solve_in_a_few_rollouts(task):
    # viewil's departures (object-first probe, corrected task starts, ...); view's are the paper's
    outs = [trial(task, s, "viewil") for s in SEEDS]
    done = [o["asks"] for o in outs if o["done"]]
    assert len(done) >= 9, done
    # rollout 1 replays the prior with its grasp row at the object's grasp estimate (1 cm off on this fake world)
    # measured: pick grasps at 1 in 5/10 (median 2.5 rollouts in all), move in 6/10 (median 2)
    assert sum(o["grasp_at"] == 1 for o in outs) >= 4, [o["grasp_at"] for o in outs]
    assert np.median(done) <= 4, done
    search_only = [trial(task, s, "viewil", object_first=False) for s in SEEDS[:4]]  # measured medians: 33.5, 21.5
    assert np.median(done) < np.median([o["asks"] for o in search_only])
