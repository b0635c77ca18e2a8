"""Learning from the robot's own camera against learning from the simulator's state, on the same recordings.

For each recording (``viewil demo record`` folders, e.g. those ``benchmarks/video_prior.py --out DIR`` made, named
``<task>-<seed>``), one trial per arm with the video prior: ``observer = "state"`` (3-D reward on the simulator's
object positions) and ``observer = "camera"`` (pixel reward and the vision grasp check from the robot's RGB-D
views). Reports per task and arm: success, mean rollouts, how often the vision grasp signal disagreed with the
simulator's holding (camera arm, every rollout), occluded views, and the median rollout wall time of each arm
with their ratio (issue 12's targets: agreement >= 98%, camera rollout <= 2x a state rollout).

``--baseline-params JSON`` adds a third arm, ``camera-baseline``: the camera arm again on a second robot with those
parameters over ``--robot-params`` (e.g. the detailed visuals, ``{"arm_visual_cell_m": 0, "floor_tile_m": 0,
"camera_layers": false}``), trial after trial with the others, so before and after are timed under the same load.

    .venv/bin/python benchmarks/vision_grasp.py --recordings /tmp/vp50 --n 10 [--explorer viewil] [--robot-params JSON]
        [--baseline-params JSON]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from view_core.config import LearnConfig
from view_core.learn import DemoCache, TrialResult, run_trial
from view_core.registry import Registry
from view_core.video_prior import recording_task

ARMS: dict[str, dict[str, Any]] = {
    "state": {"observer": "state", "reward_unit": "m"},
    "camera": {"observer": "camera", "reward_unit": "px"},
    "camera-baseline": {"observer": "camera", "reward_unit": "px"},
}
VIDEO = {"prior": "video", "noise_model": "none", "noise_std_m": 0.0, "object_noise_std_m": 0.0}


def recordings(root: Path, n: int, tasks: list[str]) -> list[Path]:
    """The first ``n`` recordings of each task under ``root`` (folders holding a scene.json), sorted by name."""
    found = []
    for task in tasks:
        mine = sorted(p for p in root.iterdir() if (p / "scene.json").is_file() and recording_task(p) == task)
        found += mine[:n]
    return found


def summarise(results: list[tuple[str, str, TrialResult]]) -> list[dict[str, Any]]:
    """One row per (task, arm): success, mean rollouts, disagreements, occlusions, median rollout wall time."""
    rows = []
    for task in sorted({t for t, _, _ in results}):
        for arm in ARMS:
            mine = [r for t, a, r in results if t == task and a == arm]
            if not mine:
                continue
            log = [rec for r in mine for rec in r.log]
            compared = [rec for rec in log if rec.holding_physics is not None]
            disagree = sum(rec.holding_physics != rec.holding_grasp for rec in compared)
            rows.append(
                {
                    "task": task,
                    "arm": arm,
                    "trials": len(mine),
                    "success": sum(r.success for r in mine) / len(mine),
                    "mean_rollouts": statistics.fmean(r.rollouts for r in mine),
                    "rollouts": len(log),
                    "disagreements": disagree if compared else None,
                    "agreement": 1 - disagree / len(compared) if compared else None,
                    "occluded_rows": sum(rec.occluded_rows for rec in log),
                    "median_rollout_ms": 1000 * statistics.median(rec.wall_s for rec in log),
                }
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--recordings", type=Path, required=True, help="folder of recording folders")
    parser.add_argument("--n", type=int, default=10, help="recordings per task (default 10)")
    parser.add_argument("--tasks", default="pick,push,move")
    parser.add_argument("--explorer", default="viewil")
    parser.add_argument(
        "--robot-params",
        type=json.loads,
        default={},
        metavar="JSON",
        help='the robot\'s parameters, e.g. \'{"image_width_px": 160, "image_height_px": 120}\'',
    )
    parser.add_argument(
        "--baseline-params",
        type=json.loads,
        default=None,
        metavar="JSON",
        help="also run the camera arm on a robot with these parameters over --robot-params (arm camera-baseline)",
    )
    parser.add_argument("--json", action="store_true", help="end with one JSON line")
    args = parser.parse_args(argv)
    if not args.recordings.is_dir():
        parser.error(f"--recordings: no such folder {args.recordings}")
    folders = recordings(args.recordings, args.n, args.tasks.split(","))
    if not folders:
        parser.error(f"--recordings: no recording folders (with a scene.json) in {args.recordings}")
    registry = Registry()
    params = {"camera": args.robot_params, "state": args.robot_params}
    if args.baseline_params is not None:
        params["camera-baseline"] = {**args.robot_params, **args.baseline_params}
    robots = {arm: registry.create("robots", "pybullet-panda", **p) for arm, p in params.items()}
    demos = {arm: DemoCache() for arm in params}
    results: list[tuple[str, str, TrialResult]] = []
    t0 = time.perf_counter()
    try:
        for folder in folders:
            task = recording_task(folder)
            mine = [arm for arm in ARMS if arm in robots]
            for arm in mine:
                config = LearnConfig(
                    task=task,
                    explorer=args.explorer,
                    video=str(folder),
                    robot_params=params[arm],
                    **VIDEO,
                    **ARMS[arm],
                )
                robot = robots[arm]
                results.append((task, arm, run_trial(config, 0, registry=registry, robot=robot, demos=demos[arm])))
            sys.stderr.write(f"{folder.name}: {' '.join(str(r.rollouts) for _, _, r in results[-len(mine) :])}\n")
    finally:
        for robot in robots.values():
            robot.close()
    rows = summarise(results)
    by = {(r["task"], r["arm"]): r for r in rows}
    print(f"{len(folders)} recordings, explorer {args.explorer}, {time.perf_counter() - t0:.0f} s")
    print("| task | arm | success | mean rollouts | agreement | occluded views | median rollout | camera / state |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        state = by.get((r["task"], "state"))
        ratio = r["median_rollout_ms"] / state["median_rollout_ms"] if state and r["arm"] != "state" else None
        agree = "" if r["agreement"] is None else f"{100 * r['agreement']:.1f}% ({r['disagreements']}/{r['rollouts']})"
        print(
            f"| {r['task']} | {r['arm']} | {100 * r['success']:.0f}% | {r['mean_rollouts']:.1f} | {agree} | "
            f"{r['occluded_rows']} | {r['median_rollout_ms']:.0f} ms | {'' if ratio is None else f'{ratio:.2f}x'} |"
        )
    if args.json:
        print(json.dumps(rows, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
