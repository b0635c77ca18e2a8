"""What one task row's optimizer costs with the physics taken out: asks until the row is within ``freeze_m``.

    .venv/bin/python benchmarks/task_row_bo.py [--seeds 40] [--sigma 0.05,0.10,0.15,0.25] [--freeze-m 0.025,0.035]
                                               [--optimizer bo] [--json]

On the simulation reward (``reward_unit = "m"``) a held row's reward is minus the 3-D distance of the object from
the demonstration's, and the held object follows the hand: the row's objective is a cone whose apex is where the
hand must be. Each seed draws that apex uniformly in the simulated robot's workspace (3 cm in from its faces),
starts the row at the apex plus N(0, sigma^2) per axis (clipped into the workspace, as the prior's point is),
builds the row's box as the paper arm does (``task_box`` with ``SplitParams``' widths, around the start and the
apex, which stands in for the demonstration's object) and asks the task rows' optimizer (``--optimizer`` with
``TASK_OPTIMIZER_DEFAULTS``' parameters, x0 = the start) until an ask lands within ``freeze_m`` of the apex, or
``--budget`` asks. An ask counts one rollout; the first is the start itself, which the paper arm's grasp-success
rollout has already run. Same arguments, same table.
"""

from __future__ import annotations

import argparse
import json
import statistics

import numpy as np
from viewil_explore.params import SplitParams
from viewil_explore.regions import task_box
from viewil_sim.world import WORKSPACE_LOWER_M, WORKSPACE_UPPER_M

from view_core.interfaces import Optimizer
from view_core.model import Box
from view_core.registry import Registry

#: apexes are drawn this far inside the workspace's faces, m
_INSET_M = 0.03


def asks_to_freeze(
    registry: Registry, optimizer: str, params: dict, *, seed: int, sigma_m: float, freeze_m: float, budget: int
) -> int:
    """Asks until one lies within ``freeze_m`` of the apex (``budget`` if none does)."""
    ws = Box(lower=np.array(WORKSPACE_LOWER_M), upper=np.array(WORKSPACE_UPPER_M))
    split = SplitParams()
    rng = np.random.default_rng(seed)
    apex = rng.uniform(ws.lower + _INSET_M, ws.upper - _INSET_M)
    start = ws.clip(apex + rng.normal(0.0, sigma_m, 3))
    box = task_box(start, apex, delta_m=split.task_delta_m, object_margin_m=split.task_object_margin_m, workspace=ws)
    opt = registry.create(Optimizer, optimizer, box, seed=seed, x0=start, **params)
    for k in range(1, budget + 1):
        x = opt.ask()
        distance_m = float(np.linalg.norm(x - apex))
        if distance_m < freeze_m:
            return k
        opt.tell(x, -distance_m)
    return budget


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--sigma", default="0.05,0.10,0.15,0.25", help="prior noise per axis, m (comma-separated)")
    ap.add_argument("--freeze-m", default=str(SplitParams().freeze_m), help="freeze distances, m (comma-separated)")
    ap.add_argument("--optimizer", default=SplitParams().task_optimizer)
    ap.add_argument("--budget", type=int, default=100)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    registry = Registry()
    split = SplitParams(task_optimizer=args.optimizer)
    params = split.task_optimizer_settings()
    rows = []
    for sigma_m in (float(s) for s in args.sigma.split(",")):
        for freeze_m in (float(f) for f in args.freeze_m.split(",")):
            asks = [
                asks_to_freeze(
                    registry,
                    args.optimizer,
                    params,
                    seed=seed,
                    sigma_m=sigma_m,
                    freeze_m=freeze_m,
                    budget=args.budget,
                )
                for seed in range(args.seeds)
            ]
            rows.append(
                {
                    "sigma_m": sigma_m,
                    "freeze_m": freeze_m,
                    "mean": statistics.fmean(asks),
                    "median": statistics.median(asks),
                    "p90": float(np.percentile(asks, 90)),
                    "max": max(asks),
                    "budget_hit": sum(a >= args.budget for a in asks),
                }
            )
    if args.json:
        print(json.dumps({"optimizer": args.optimizer, "params": params, "seeds": args.seeds, "rows": rows}))
        return
    print(f"optimizer {args.optimizer} {params}, {args.seeds} seeds")
    print("sigma_m  freeze_m  mean  median  p90  max  budget_hit")
    for r in rows:
        print(
            f"{r['sigma_m']:7.2f}  {r['freeze_m']:8.3f}  {r['mean']:4.1f}  {r['median']:6.1f}  {r['p90']:3.0f}"
            f"  {r['max']:3d}  {r['budget_hit']:10d}"
        )


if __name__ == "__main__":
    main()
