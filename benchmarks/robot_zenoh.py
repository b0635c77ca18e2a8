"""The extra wall time of learning over zenoh: the same trials in process and through a robot host (issue 13's
"<= 10% extra wall time" target).

    .venv/bin/python benchmarks/robot_zenoh.py [--seeds 5] [--task pick] [--budget 20] [--explorer viewil]
        [--noise 0.05] [--video-dir DIR] [--json]

For each seed, one learn trial (``view_core.learn.run_trial``: a ``video-truth`` prior from a simulated human video
with Gaussian noise on the hand, the state observer: the learn loop of ``tests/plugins/test_robot_host.py``) twice,
one right after the other: on ``pybullet-panda`` in this process, and on ``ur10-zenoh`` talking to ``viewil
robot-host --config examples/robot/host-sim.toml`` (another process, its own free port, the same simulated Panda
behind it). The two must give the same trial, bit for bit but for wall times (checked). Figures:

- ``wall_ratio``: the zenoh trials' total wall time over the in-process trials' (``TrialResult.wall_s``);
- ``rollout_ms``: the median time of one ``Robot.execute`` (a rollout) in each arm, and ``rollout_overhead_ms``, the
  median over rollouts of the paired difference (the same plan, executed in both arms); split into
  ``transport_ms`` (the client's round trip less the host's own time for the command, ``ZenohRobot.last_host_wall_s``:
  encoding, zenoh, decoding, validation) and ``host_minus_local_execute_ms`` (the host process's execute against the
  in-process one: the same physics, in another process);
- ``reset_overhead_ms``: the paired difference for ``Robot.reset``.

Each arm runs one unmeasured trial first (imports, caches), and the order of the two arms alternates by seed.

The host runs on the same machine as the learner (loopback), so its physics competes with the learner for the cores.
The video is recorded once, into ``--video-dir`` (reused when it is there).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

from viewil_robot import ZenohRobot
from viewil_sim import PandaWorld

from view_core.config import LearnConfig
from view_core.demo_record import HumanDemo
from view_core.learn import run_trial

ROOT = Path(__file__).resolve().parents[1]
HOST_SIM = ROOT / "examples" / "robot" / "host-sim.toml"


class _Timed:
    """Times every execute and reset of the robot class it is mixed into (seconds, in call order)."""

    def _timings(self) -> dict[str, list[float]]:
        if not hasattr(self, "_t"):
            self._t: dict[str, list[float]] = {"execute": [], "reset": []}
        return self._t

    def execute(self, plan: Any, **kw: Any) -> Any:
        t0 = time.perf_counter()
        out = super().execute(plan, **kw)  # type: ignore[misc]
        self._timings()["execute"].append(time.perf_counter() - t0)
        return out

    def reset(self, **kw: Any) -> None:
        t0 = time.perf_counter()
        super().reset(**kw)  # type: ignore[misc]
        self._timings()["reset"].append(time.perf_counter() - t0)


class TimedPanda(_Timed, PandaWorld):
    pass


class TimedZenoh(_Timed, ZenohRobot):
    """Also keeps the host's own time of each execute (``last_host_wall_s``)."""

    def execute(self, plan: Any, **kw: Any) -> Any:
        out = super().execute(plan, **kw)
        self._timings().setdefault("host", []).append(self.last_host_wall_s or 0.0)
        return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def robot_host(folder: Path) -> Iterator[int]:
    """``viewil robot-host`` on host-sim.toml at a free port, in its own process; yields the port."""
    port = _free_port()
    config = folder / f"host-{port}.toml"
    config.write_text(HOST_SIM.read_text().replace("127.0.0.1:7447", f"127.0.0.1:{port}"))
    viewil = Path(sys.executable).parent / "viewil"
    errors = folder / f"host-{port}.stderr"
    with errors.open("w") as err:  # the host keeps its own copy of the descriptor
        proc = subprocess.Popen(
            [str(viewil), "robot-host", "--config", str(config)],
            stdout=subprocess.PIPE,
            stderr=err,
            stdin=subprocess.DEVNULL,
            text=True,
            env={**os.environ, "OMP_NUM_THREADS": "1"},
        )
    try:
        assert proc.stdout is not None
        for _ in range(50):  # pybullet prints to stdout too
            line = proc.stdout.readline()
            if "serving viewil/robots/sim" in line or not line:
                break
        if "serving viewil/robots/sim" not in line:
            raise SystemExit(f"the robot host did not start: {line!r}\n{errors.read_text()[-2000:]}")
        yield port
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()


def _paired_ms(a: list[float], b: list[float]) -> float:
    return statistics.median((y - x) * 1000 for x, y in zip(a, b, strict=True)) if a else float("nan")


def _same(a: Any, b: Any) -> bool:
    """The two trials' results are the same but for wall times."""

    def strip(result: Any) -> dict[str, Any]:
        out = result.to_dict()
        out.pop("wall_s")
        for rec in out["log"]:
            rec.pop("wall_s")
        return dict(out)

    return strip(a) == strip(b)


def measure(seeds: int, task: str, budget: int, explorer: str, noise_m: float, video_dir: Path) -> dict[str, Any]:
    recording = video_dir / task
    if not (recording / "recording.json").exists():
        PandaWorld().record_human(HumanDemo(task=task, width_px=320, height_px=240), recording)
    config = LearnConfig(
        task=task,
        prior="video-truth",
        video=str(recording),
        explorer=explorer,
        noise_model="gaussian",
        noise_std_m=noise_m,
        object_noise_std_m=0.0,
        reward_unit="m",
        budget=budget,
    )
    rows = []
    local_exec: list[float] = []
    remote_exec: list[float] = []
    local_reset: list[float] = []
    remote_reset: list[float] = []
    host_exec: list[float] = []
    with tempfile.TemporaryDirectory() as tmp, robot_host(Path(tmp)) as port:
        endpoint = (f"tcp/127.0.0.1:{port}",)
        # one unmeasured trial in each arm first: the first trial of a process pays for imports and caches
        with TimedPanda() as world, TimedZenoh(connect=endpoint) as robot:
            run_trial(config, 10_000, robot=world)
            run_trial(config, 10_000, robot=robot)
        for seed in range(seeds):
            world, robot = TimedPanda(), TimedZenoh(connect=endpoint)
            # alternate which arm goes first, so that a drift in the machine's load does not favour one
            for arm in ("local", "zenoh") if seed % 2 == 0 else ("zenoh", "local"):
                if arm == "local":
                    with world:
                        local = run_trial(config, seed, robot=world)
                else:
                    with robot:
                        remote = run_trial(config, seed, robot=robot)
            if not _same(local, remote):
                raise SystemExit(f"seed {seed}: over zenoh {remote.summary()}, in process {local.summary()}")
            lt, rt = world._timings(), robot._timings()
            local_exec += lt["execute"]
            remote_exec += rt["execute"]
            local_reset += lt["reset"]
            remote_reset += rt["reset"]
            host_exec += rt["host"]
            rows.append(
                {
                    "seed": seed,
                    "rollouts": local.rollouts,
                    "success": local.success,
                    "local_s": round(local.wall_s, 3),
                    "zenoh_s": round(remote.wall_s, 3),
                    "ratio": round(remote.wall_s / local.wall_s, 4),
                    "rollout_overhead_ms": round(_paired_ms(lt["execute"], rt["execute"]), 3),
                }
            )
    local_s = sum(r["local_s"] for r in rows)
    zenoh_s = sum(r["zenoh_s"] for r in rows)
    return {
        "task": task,
        "seeds": seeds,
        "budget": budget,
        "explorer": explorer,
        "noise_m": noise_m,
        "trials": rows,
        "rollouts": len(local_exec),
        "local_s": round(local_s, 3),
        "zenoh_s": round(zenoh_s, 3),
        "wall_ratio": round(zenoh_s / local_s, 4),
        "rollout_ms": {
            "local": round(statistics.median(local_exec) * 1000, 3),
            "zenoh": round(statistics.median(remote_exec) * 1000, 3),
        },
        "rollout_overhead_ms": round(_paired_ms(local_exec, remote_exec), 3),
        # of that: the transport (the round trip less the host's own time), and the host's physics against ours
        "transport_ms": round(_paired_ms(host_exec, remote_exec), 3),
        "host_minus_local_execute_ms": round(_paired_ms(local_exec, host_exec), 3),
        "reset_overhead_ms": round(_paired_ms(local_reset, remote_reset), 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=5, help="trials per arm (seeds 0..N-1)")
    parser.add_argument("--task", default="pick", choices=["pick", "push", "move"])
    parser.add_argument("--budget", type=int, default=20, help="rollouts per trial at most")
    parser.add_argument("--explorer", default="viewil", choices=["view", "viewil"])
    parser.add_argument("--noise", type=float, default=0.05, help="Gaussian noise on the hand prior, m")
    parser.add_argument("--video-dir", default=None, help="where the human video is recorded (default: a temp dir)")
    parser.add_argument("--json", action="store_true", help="one JSON line instead of the table")
    args = parser.parse_args()
    if args.seeds < 1:
        parser.error("--seeds must be at least 1")
    with tempfile.TemporaryDirectory() as tmp:
        figures = measure(args.seeds, args.task, args.budget, args.explorer, args.noise, Path(args.video_dir or tmp))
    if args.json:
        print(json.dumps(figures, sort_keys=True))
        return
    print(f"{'seed':>4} {'rollouts':>8} {'success':>7} {'in process s':>12} {'zenoh s':>8} {'ratio':>6} {'rt ms':>7}")
    for r in figures["trials"]:
        print(
            f"{r['seed']:>4} {r['rollouts']:>8} {r['success']!s:>7} {r['local_s']:>12.2f} {r['zenoh_s']:>8.2f} "
            f"{r['ratio']:>6.3f} {r['rollout_overhead_ms']:>7.2f}"
        )
    print(
        f"total: {figures['local_s']:.2f} s in process, {figures['zenoh_s']:.2f} s over zenoh: ratio "
        f"{figures['wall_ratio']:.3f}; per rollout (median of {figures['rollouts']}): "
        f"{figures['rollout_ms']['local']:.1f} ms in process, {figures['rollout_ms']['zenoh']:.1f} ms over zenoh, "
        f"difference {figures['rollout_overhead_ms']:.2f} ms (transport {figures['transport_ms']:.2f} ms, the host's "
        f"execute against ours {figures['host_minus_local_execute_ms']:.2f} ms); per reset "
        f"{figures['reset_overhead_ms']:.2f} ms"
    )


if __name__ == "__main__":
    main()
