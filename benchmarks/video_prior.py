"""Accuracy and speed of prior extraction from simulated human demonstrations (issue 11's video targets).

    .venv/bin/python benchmarks/video_prior.py --n 10 [--tasks pick,push,move] [--out DIR] [--json]

Records ``--n`` demonstrations per task (``view_core.demo_record.record`` with ``HumanDemo(task, clutter=seed % 6,
seed)``, seeds 0..n-1, 640x480, 20 fps) into ``--out`` (``OUT/{task}-{seed:03d}``; a recording already there is
reused, so a re-run measures without re-recording), runs ``extract_prior`` (``marker`` + ``color`` + ``squishe``)
on each in this process and compares it with ``truth.json`` (read here, for evaluation only; the pipeline never
reads it). Per recording:

- ``tag_ok``: the extracted tag is truth's ``tag``;
- ``waypoint_max_m``: the largest distance of a compressed waypoint to the true wrist path (the polyline through
  truth ``wrist_m``), target <= 3 cm for every waypoint;
- ``pixel_median_px``: the median distance of the object pixel track to the true object centre projected by the
  recording's camera, over the frames the extraction did not flag occluded, target <= 3 px;
- ``onset_frames``, ``release_frames``: extracted minus true first and last contact frame of each true contact
  interval (the extracted interval overlapping it most; None when none does), target |d| <= 2 with no extra
  extracted interval;
- ``start_error_m``: the distance of the object track's first 3-D point to the object's true start, target
  median <= 1.5 cm;
- ``frames_per_s``: frames over the wall time of ``extract_prior`` (one process, OpenCV on ``--threads`` 1 by
  default: one core), target >= 30.

Prints a per-task table, then (``--json``) one JSON line with the per-task summaries and per-recording rows.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

TASKS = ("pick", "push", "move")
TARGETS = {"waypoint_m": 0.03, "pixel_px": 3.0, "start_m": 0.015, "tag": 0.98, "fps": 30.0}
CONTACT_TOL_FRAMES = 2


# pure metrics --------------------------------------------------------------------------------------------------------
def polyline_distance_m(points_m: np.ndarray, path_m: np.ndarray) -> np.ndarray:
    """points_m: (K, 3), path_m: (N, 3) vertices of a polyline -> (K,) each point's distance to the polyline, m."""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    v = np.asarray(path_m, dtype=np.float64).reshape(-1, 3)
    if v.shape[0] == 1:
        return np.asarray(np.linalg.norm(p - v[0], axis=1))
    a, b = v[:-1], v[1:]  # (S, 3) segments
    ab = b - a
    length2 = np.einsum("sd,sd->s", ab, ab)
    ap = p[:, None, :] - a[None, :, :]  # (K, S, 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(length2 > 0, np.einsum("ksd,sd->ks", ap, ab) / length2, 0.0)
    s = np.clip(s, 0.0, 1.0)
    nearest = a[None, :, :] + s[:, :, None] * ab[None, :, :]
    return np.asarray(np.min(np.linalg.norm(p[:, None, :] - nearest, axis=2), axis=1))


def runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index, inclusive, of every run of True in ``flags`` (N,) bool."""
    c = np.asarray(flags, dtype=bool)
    edges = np.diff(np.concatenate([[False], c, [False]]).astype(np.int8))
    return [(int(s), int(e) - 1) for s, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True)]


def match_intervals(
    found: list[tuple[int, int]], truth: list[tuple[int, int]]
) -> tuple[list[int | None], list[int | None], int]:
    """Onset and release errors, frames (found minus truth), per true interval, and the number of extra found ones.

    Each true interval is matched to the found interval overlapping it most (None, None when none overlaps); a
    found interval matched to no true one is extra.
    """
    onsets: list[int | None] = []
    releases: list[int | None] = []
    used: set[int] = set()
    for a, b in truth:
        overlaps = [(min(b, d) - max(a, c) + 1, k) for k, (c, d) in enumerate(found)]
        best = max(overlaps, default=(0, -1))
        if best[0] <= 0:
            onsets.append(None)
            releases.append(None)
            continue
        used.add(best[1])
        c, d = found[best[1]]
        onsets.append(c - a)
        releases.append(d - b)
    return onsets, releases, len(found) - len(used)


def contact_ok(onsets: list[int | None], releases: list[int | None], extra: int, tol_frames: int) -> bool:
    """Every true interval found, its onset and release within ``tol_frames``, and nothing extra."""
    errors = onsets + releases
    return extra == 0 and all(e is not None and abs(e) <= tol_frames for e in errors)


def pixel_errors_px(pixels_px: np.ndarray, truth_px: np.ndarray, use: np.ndarray) -> np.ndarray:
    """pixels_px, truth_px: (N, 2); use: (N,) bool -> the distances, px, of the rows in ``use`` with both finite."""
    p = np.asarray(pixels_px, dtype=np.float64)
    q = np.asarray(truth_px, dtype=np.float64)
    keep = np.asarray(use, dtype=bool) & np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(q), axis=1)
    return np.asarray(np.linalg.norm(p[keep] - q[keep], axis=1))


# recording and measuring ---------------------------------------------------------------------------------------------
def ensure_recording(out: Path, task: str, seed: int) -> tuple[Path, float | None]:
    """The recording of (task, seed) under ``out``, recorded unless it is there; (folder, recording wall s or None)."""
    folder = out / f"{task}-{seed:03d}"
    if (folder / "recording.json").is_file() and (folder / "truth.json").is_file():
        return folder, None
    from view_core.demo_record import HumanDemo, record

    if folder.exists():  # a recording cut short: start it again
        import shutil

        shutil.rmtree(folder)
    t0 = time.perf_counter()
    record(HumanDemo(task=task, clutter=seed % 6, seed=seed), folder)  # type: ignore[arg-type]
    return folder, time.perf_counter() - t0


def measure(folder: Path) -> dict[str, Any]:
    """Extract the prior of ``folder`` and compare it with its truth.json (module docstring)."""
    from view_core.prior_extract import extract_prior

    truth = json.loads((folder / "truth.json").read_text(encoding="utf-8"))
    t0 = time.perf_counter()
    ex = extract_prior(folder)
    wall = time.perf_counter() - t0
    n = len(ex)
    true_wrist = np.asarray(truth["wrist_m"], dtype=np.float64)
    wp = polyline_distance_m(ex.waypoints.hand.positions_m, true_wrist)
    dense = np.linalg.norm(ex.prior.hand.positions_m - true_wrist, axis=1)
    obj = next(o for o in truth["objects"] if o["label"] == truth["tag"])
    true_obj = np.asarray(obj["positions_m"], dtype=np.float64)
    pixels = ex.prior.obj.pixels if ex.prior.obj.pixels is not None else np.full((n, 2), np.nan)
    pix = pixel_errors_px(pixels, ex.camera.project(true_obj), ~ex.object_occluded)
    onsets, releases, extra = match_intervals(runs(ex.prior.hand.contact), runs(np.asarray(truth["contact"])))
    start = float(np.linalg.norm(ex.prior.obj.positions_m[0] - true_obj[0]))
    return {
        "recording": folder.name,
        "n_frames": n,
        "tag": ex.tag,
        "tag_ok": ex.tag == truth["tag"],
        "n_waypoints": len(ex.kept),
        "waypoint_max_m": float(wp.max()),
        "wrist_median_m": float(np.median(dense)),
        "pixel_median_px": float(np.median(pix)) if pix.size else None,
        "onset_frames": onsets,
        "release_frames": releases,
        "extra_contacts": extra,
        "contact_ok": contact_ok(onsets, releases, extra, CONTACT_TOL_FRAMES),
        "start_error_m": start,
        "extract_s": wall,
        "frames_per_s": n / wall,
    }


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One task's (or all tasks') figures and whether each target is met."""
    wp = [r["waypoint_max_m"] for r in rows]
    pix = [r["pixel_median_px"] for r in rows if r["pixel_median_px"] is not None]
    start = [r["start_error_m"] for r in rows]
    n = len(rows)
    out = {
        "n": n,
        "tag_right": sum(r["tag_ok"] for r in rows) / n,
        "waypoints_within_3cm": sum(w <= TARGETS["waypoint_m"] for w in wp) / n,
        "waypoint_max_m": max(wp),
        "waypoint_max_median_m": statistics.median(wp),
        "wrist_median_m": statistics.median(r["wrist_median_m"] for r in rows),
        "pixel_median_px": statistics.median(pix) if pix else None,
        "contact_within_2": sum(r["contact_ok"] for r in rows) / n,
        "onsets": sorted(e for r in rows for e in r["onset_frames"] if e is not None),
        "releases": sorted(e for r in rows for e in r["release_frames"] if e is not None),
        "start_median_m": statistics.median(start),
        "frames_per_s": sum(r["n_frames"] for r in rows) / sum(r["extract_s"] for r in rows),
    }
    out["met"] = {
        "tag": out["tag_right"] >= TARGETS["tag"],
        "waypoints": out["waypoints_within_3cm"] == 1.0,
        "pixels": out["pixel_median_px"] is not None and out["pixel_median_px"] <= TARGETS["pixel_px"],
        "contact": out["contact_within_2"] == 1.0,
        "start": out["start_median_m"] <= TARGETS["start_m"],
        "speed": out["frames_per_s"] >= TARGETS["fps"],
    }
    return out


def _table(summaries: dict[str, dict[str, Any]]) -> str:
    head = (
        f"{'task':<6} {'n':>3} {'tag':>5} {'wp<=3cm':>7} {'wp max cm':>9} {'wp med':>6} {'wrist med':>9} "
        f"{'px med':>6} {'contact':>7} {'onset':>11} {'release':>11} {'start cm':>8} {'fps':>5}"
    )
    lines = [head]
    for task, s in summaries.items():
        on, off = s["onsets"], s["releases"]
        lines.append(
            f"{task:<6} {s['n']:>3} {s['tag_right']:>5.0%} {s['waypoints_within_3cm']:>7.0%} "
            f"{100 * s['waypoint_max_m']:>9.2f} {100 * s['waypoint_max_median_m']:>6.2f} "
            f"{100 * s['wrist_median_m']:>9.2f} "
            f"{s['pixel_median_px'] if s['pixel_median_px'] is not None else float('nan'):>6.2f} "
            f"{s['contact_within_2']:>7.0%} {f'{min(on)}..{max(on)}' if on else '-':>11} "
            f"{f'{min(off)}..{max(off)}' if off else '-':>11} {100 * s['start_median_m']:>8.2f} "
            f"{s['frames_per_s']:>5.1f}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10, help="recordings per task (seeds 0..n-1)")
    ap.add_argument("--tasks", default=",".join(TASKS), help="comma-separated: pick, push, move")
    ap.add_argument("--out", default="/tmp/viewil_video_prior", help="folder of the recordings (reused)")
    ap.add_argument("--json", action="store_true", help="end with one JSON line")
    ap.add_argument("--threads", type=int, default=1, help="OpenCV threads (default 1: one core)")
    args = ap.parse_args(argv)
    import cv2

    cv2.setNumThreads(args.threads)
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    bad = [t for t in tasks if t not in TASKS]
    if bad or args.n < 1:
        ap.error(f"--tasks must be among {', '.join(TASKS)} (got {', '.join(bad)}); --n >= 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: dict[str, list[dict[str, Any]]] = {}
    for task in tasks:
        for seed in range(args.n):
            folder, rec_s = ensure_recording(out, task, seed)
            row = measure(folder)
            row["record_s"] = rec_s
            rows.setdefault(task, []).append(row)
            sys.stderr.write(
                f"{folder.name}: tag {row['tag']} wp {100 * row['waypoint_max_m']:.2f} cm px "
                f"{row['pixel_median_px']} on {row['onset_frames']} off {row['release_frames']} "
                f"start {100 * row['start_error_m']:.2f} cm {row['frames_per_s']:.1f} f/s\n"
            )
    summaries = {task: summarise(r) for task, r in rows.items()}
    summaries["all"] = summarise([r for rs in rows.values() for r in rs])
    print(_table(summaries))
    if args.json:
        print(json.dumps({"summary": summaries, "recordings": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
