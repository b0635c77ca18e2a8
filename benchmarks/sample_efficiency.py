"""Sample efficiency of an explorer: N seeds per task at one noise level, in parallel processes.

    .venv/bin/python benchmarks/sample_efficiency.py --seeds 20 --noise 0.15 [--explorer view] [--workers 2] [--json]

Prints, per task: success rate, mean rollouts (over all trials; a failure counts its whole budget, as in the paper's
plots), mean rollouts of the successful trials, median trial wall time. Each trial is ``run_trial(config, seed)``;
the same command prints the same table.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from view_core.config import LearnConfig
from view_core.interfaces import Robot
from view_core.learn import DemoCache, TrialResult, run_trial
from view_core.registry import Registry

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before any plugin imports torch


class _Session:
    """What one worker process keeps across its trials: its registry, its simulated world (created at the first
    trial) and the demonstrations recorded on that world."""

    def __init__(self) -> None:
        self.registry = Registry()
        self.world: Robot | None = None
        self.demos = DemoCache()

    def run(self, cfg: LearnConfig, seed: int) -> TrialResult:
        if self.world is None:
            self.world = self.registry.create("robots", cfg.robot, **cfg.robot_params)
            self.world.connect()
        return run_trial(cfg, seed, registry=self.registry, robot=self.world, demos=self.demos)


_SESSION: _Session | None = None  # this worker process's


def _trial(args: tuple[dict[str, Any], int]) -> dict[str, Any]:
    global _SESSION
    if _SESSION is None:
        _SESSION = _Session()
    res = _SESSION.run(LearnConfig(**args[0]), args[1])
    return res.summary() | {"rollout_ms": [r.wall_s * 1000 for r in res.log]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", default="pick,push,move")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--noise", type=float, default=0.15)
    ap.add_argument("--explorer", default="view")
    ap.add_argument("--compressor", default="squishe")
    ap.add_argument("--budget", type=int, default=100)
    ap.add_argument("--explorer-params", default="{}", help="JSON object passed to the explorer")
    ap.add_argument("--reward-unit", choices=["px", "m"], default=None, help="reward_unit (default: LearnConfig's)")
    ap.add_argument("--object-noise", type=float, default=None, help="object_noise_std_m (default: LearnConfig's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    base: dict[str, Any] = {
        "noise_std_m": a.noise,
        "explorer": a.explorer,
        "explorer_params": json.loads(a.explorer_params),
        "compressor": a.compressor,
        "budget": a.budget,
    }
    if a.reward_unit is not None:
        base["reward_unit"] = a.reward_unit
    if a.object_noise is not None:
        base["object_noise_std_m"] = a.object_noise
    jobs = [(base | {"task": t}, s) for t in a.tasks.split(",") for s in range(a.first_seed, a.first_seed + a.seeds)]
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        results = list(pool.map(_trial, jobs))
    rows = []
    for task in a.tasks.split(","):
        rs = [r for r in results if r["task"] == task]
        ok = [r for r in rs if r["success"]]
        rows.append(
            {
                "task": task,
                "trials": len(rs),
                "success_rate": len(ok) / len(rs),
                "mean_rollouts": statistics.mean(r["rollouts"] for r in rs),
                "mean_rollouts_success": statistics.mean(r["rollouts"] for r in ok) if ok else float("nan"),
                "median_trial_s": statistics.median(r["wall_s"] for r in rs),
                "median_rollout_ms": statistics.median(ms for r in rs for ms in r["rollout_ms"]),
                "failures": [(r["seed"], r["physics_reason"]) for r in rs if not r["success"]],
            }
        )
    if a.json:
        print(json.dumps(rows))
        return
    print(f"explorer={a.explorer} {a.explorer_params} compressor={a.compressor} noise={a.noise} seeds={a.seeds}")
    print(f"{'task':6s} {'success':>8s} {'rollouts':>9s} {'(ok)':>6s} {'trial s':>8s} {'rollout ms':>10s}")
    for r in rows:
        print(
            f"{r['task']:6s} {r['success_rate'] * 100:7.0f}% {r['mean_rollouts']:9.1f}"
            f" {r['mean_rollouts_success']:6.1f} {r['median_trial_s']:8.2f} {r['median_rollout_ms']:10.1f}"
        )
        for seed, why in r["failures"]:
            print(f"    seed {seed}: {why}")


if __name__ == "__main__":
    main()
