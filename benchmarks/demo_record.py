"""How fast ``viewil demo record`` records: frames per second, serial against parallel, in the same run.

For each ``--cases`` entry (task:clutter) it records the same request ``--repeats`` times with ``workers=1`` (every
frame drawn in this process after the simulation) and with ``--workers`` render processes (default: the available
cores), alternating which goes first, with ``viewil_sim.human.record_human`` at ``--width`` x ``--height``; it
times each from the call to the recording opening (what ``viewil demo record`` reports as frames/s: that excludes
the interpreter's start and imports) and sums the CPU time of this process and of its helpers. It checks that both
ways wrote the same files, byte for byte, and prints a table of medians; ``--json`` adds one JSON line.

``--labels`` records the segmentation too (``viewil demo record --labels``). ``--ceiling`` first measures, in one
world, what the drawing costs per frame in CPU seconds: the render (``FrameGrabber.grab``, with the segmentation
pass under ``--labels``) and the labelling, encoding and writing (``RecordingWriter.write``), each alone; with C
cores the frame rate cannot exceed C over their sum, less the fixed costs (the simulation, each process's
interpreter, world and renderer start, the two warm-up renders per world). With it, each case's line also
gives the fixed CPU seconds of a recording: its CPU time less its frames times that cost per frame (the serial and
the parallel arm's medians; the parallel arm's includes each helper's start). CPU seconds depend on the machine's
load much less than wall time does.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/demo_record.py --cases pick:0,push:2,move:5,sequence:2 --ceiling
"""

from __future__ import annotations

import argparse
import filecmp
import json
import logging
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any


def _cpu_s() -> tuple[float, float]:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, kids.ru_utime + kids.ru_stime


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


def same_files(a: Path, b: Path) -> bool:
    """Whether folders ``a`` and ``b`` hold the same files with the same bytes."""
    fa, fb = _files(a), _files(b)
    return fa == fb and all(filecmp.cmp(a / f, b / f, shallow=False) for f in fa)


class _Split(logging.Handler):
    """Keeps the last 'chunks drawn' line that ``viewil_sim.human_render`` logs."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.last = ""

    def emit(self, record: logging.LogRecord) -> None:
        self.last = record.getMessage()


def record_once(args: argparse.Namespace, task: str, clutter: int, workers: int, out: Path) -> dict[str, Any]:
    from viewil_sim import PandaWorld
    from viewil_sim.human import record_human

    from view_core.demo_record import HumanDemo
    from view_core.recording import open_recording

    world = PandaWorld()
    demo = HumanDemo(
        task=task,  # type: ignore[arg-type]
        clutter=clutter,
        seed=args.seed,
        fps=20,
        width_px=args.width,
        height_px=args.height,
        renderer=args.renderer,
        labels=args.labels,
    )
    cpu0, kids0 = _cpu_s()
    t0 = time.perf_counter()
    record_human(world.config, demo, out_dir=out, workspace=world.workspace, workers=workers)
    n = len(open_recording(out))
    wall = time.perf_counter() - t0
    cpu1, kids1 = _cpu_s()
    cpu = (cpu1 - cpu0) + (kids1 - kids0)
    return {"frames": n, "wall_s": wall, "fps": n / wall, "cpu_s": cpu, "cpu_ms_per_frame": 1e3 * cpu / n}


def ceiling(args: argparse.Namespace, task: str, clutter: int, n: int = 24) -> dict[str, float]:
    """CPU seconds per frame of drawing (grab) and of writing (label, encode, write), each measured alone."""
    import numpy as np
    from viewil_sim import PandaWorld
    from viewil_sim.human import HumanWorld, make_rig, plan_demo
    from viewil_sim.renderer import label_image

    from view_core.recording import RecordingWriter

    world = PandaWorld()
    cfg = world.config
    rig = make_rig(cfg, args.width, args.height)
    plan = plan_demo(task, cfg, clutter=clutter, workspace=world.workspace, camera=rig.camera, seed=args.seed)
    t = time.process_time()
    hw = HumanWorld(cfg, rig, plan, args.renderer, labels=args.labels)
    build = time.process_time() - t
    folder = Path(tempfile.mkdtemp(prefix="viewil-bench-ceiling-"))
    try:
        t = time.process_time()
        _, poses = hw.simulate(12, 20.0)  # 12 physics steps (240 Hz) a frame at 20 fps
        sim = (time.process_time() - t) / len(poses)
        t = time.process_time()
        hw.grabber.warm_up()
        warm = time.process_time() - t
        writer = RecordingWriter(
            path=folder / "r",
            camera=rig.camera,
            png_compression=1,
            segmentation_labels=hw.segmentation_labels if args.labels else None,
        )
        grab, write = [], []
        for i in np.linspace(0, len(poses) - 1, n).astype(int):
            hw.layout.apply(hw.client, poses[i])
            t = time.process_time()
            rgb, depth, raw = hw.grabber.grab(links=args.labels)
            grab.append(time.process_time() - t)
            t = time.process_time()
            writer.write(
                len(write) / 20.0, rgb, depth, None if raw is None else label_image(raw, hw.segmentation_table)
            )
            write.append(time.process_time() - t)
    finally:
        hw.close()
        shutil.rmtree(folder, ignore_errors=True)
    return {
        "world_build_s": build,
        "warm_up_s": warm,
        "simulate_ms_per_frame": 1e3 * sim,
        "grab_ms": 1e3 * statistics.median(grab),
        "write_ms": 1e3 * statistics.median(write),
    }


def main() -> int:
    from viewil_sim.human_render import available_cores

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="pick:0,push:2,move:5,sequence:2", help="task:clutter, comma-separated")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--renderer", default="egl", help="egl (default), auto or tiny")
    ap.add_argument("--workers", type=int, default=available_cores(), help="render processes of the parallel arm")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--ceiling", action="store_true", help="first measure the drawing's CPU cost per frame")
    ap.add_argument("--labels", action="store_true", help="record the segmentation too (demo record --labels)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    split = _Split()
    logging.getLogger("viewil_sim.human_render").addHandler(split)
    logging.getLogger("viewil_sim.human_render").setLevel(logging.INFO)
    warnings.simplefilter("ignore")  # the EGL fallback warning, where --renderer auto falls back
    cases = [(c.split(":")[0], int(c.split(":")[1])) for c in args.cases.split(",")]
    print(
        f"demo record, {args.width}x{args.height}, renderer {args.renderer}, labels {args.labels}, seed {args.seed}, "
        f"{available_cores()} cores available, parallel arm: {args.workers} workers; "
        f"load average {os.getloadavg()[0]:.2f}",
        flush=True,
    )
    summary: dict[str, Any] = {"cases": [], "load_average_start": os.getloadavg()[0]}
    per = None
    if args.ceiling:
        c = ceiling(args, *cases[0])
        per = c["grab_ms"] + c["write_ms"] + c["simulate_ms_per_frame"]
        print(
            f"ceiling ({cases[0][0]}, clutter {cases[0][1]}): grab {c['grab_ms']:.1f} ms + write {c['write_ms']:.1f} ms"
            f" + physics {c['simulate_ms_per_frame']:.1f} ms = {per:.1f} ms CPU a frame -> at most "
            f"{1e3 / per:.1f} frames/s a core, {args.workers * 1e3 / per:.1f} on {args.workers}; fixed: world "
            f"{c['world_build_s']:.2f} s, warm-up {c['warm_up_s']:.2f} s CPU per process",
            flush=True,
        )
        summary["ceiling"] = c
    root = Path(tempfile.mkdtemp(prefix="viewil-bench-record-"))
    try:
        print(
            f"{'task':>9} {'clutter':>7} {'frames':>6} {'serial fps':>10} {'parallel fps':>12} {'speed-up':>8} "
            f"{'cpu ms/frame s|p':>17} {'fixed cpu s s|p':>15} {'identical':>9}  split (last parallel run)",
            flush=True,
        )
        for task, clutter in cases:
            runs: dict[str, list[dict[str, Any]]] = {"serial": [], "parallel": []}
            identical = True
            for r in range(args.repeats):
                order = [("serial", 1), ("parallel", args.workers)]
                for arm, workers in order if r % 2 == 0 else order[::-1]:
                    runs[arm].append(record_once(args, task, clutter, workers, root / f"{task}-{r}-{arm}"))
                identical &= same_files(root / f"{task}-{r}-serial", root / f"{task}-{r}-parallel")
                for arm in runs:
                    shutil.rmtree(root / f"{task}-{r}-{arm}")
            s_fps = statistics.median(x["fps"] for x in runs["serial"])
            p_fps = statistics.median(x["fps"] for x in runs["parallel"])
            s_cpu = statistics.median(x["cpu_ms_per_frame"] for x in runs["serial"])
            p_cpu = statistics.median(x["cpu_ms_per_frame"] for x in runs["parallel"])
            frames = runs["serial"][0]["frames"]
            fixed = "" if per is None else f"{frames * (s_cpu - per) / 1e3:.2f}|{frames * (p_cpu - per) / 1e3:.2f}"
            print(
                f"{task:>9} {clutter:>7} {frames:>6} {s_fps:>10.1f} {p_fps:>12.1f} "
                f"{p_fps / s_fps:>7.2f}x {s_cpu:>8.0f}|{p_cpu:<8.0f} {fixed:>15} {identical!s:>9}  {split.last}",
                flush=True,
            )
            summary["cases"].append(
                {"task": task, "clutter": clutter, "runs": runs, "identical": identical, "split": split.last}
            )
    finally:
        shutil.rmtree(root, ignore_errors=True)
    summary["load_average_end"] = os.getloadavg()[0]
    print(f"load average at the end {summary['load_average_end']:.2f}", flush=True)
    if args.json:
        print(json.dumps(summary))
    return 0 if all(c["identical"] for c in summary["cases"]) else 1


if __name__ == "__main__":
    sys.exit(main())
