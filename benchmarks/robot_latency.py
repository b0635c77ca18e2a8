"""Round trips to a robot host over zenoh on loopback: bare zenoh, state, validate + a no-op execute, and RGB-D
waypoint views at 640 x 480.

    .venv/bin/python benchmarks/robot_latency.py [--n 2000] [--json]

"No-op execute": the host decodes and validates the plan, checks its limits and the client's liveliness token, runs it
on ``NoOpBackend`` (which returns at once, reporting the waypoints as reached) and replies with the rollout; the
client decodes and validates the reply. The physics of the sim backend (tens of ms per plan) is left out, so the figure
is the protocol's own cost. Frames: one execute of a 30-waypoint plan whose reply carries 30 RGB (uint8) + depth
(float32) views of 640 x 480; frames per second = 30 / its round trip.
"""

from __future__ import annotations

import argparse
import json
import socket
import statistics
import time
from typing import Any

import numpy as np
from viewil_robot import Backend, RobotHost, ZenohRobot, load_host_config
from viewil_robot.config import ZenohSettings
from viewil_robot.transport import open_session

from view_core.model import Box, Camera, Plan, RolloutResult, Scene

EXAMPLE = "examples/robot/host-sim.toml"


class NoOpBackend(Backend):
    """Moves nothing: each plan is reported as reached at once (what the benchmark leaves of a backend)."""

    name = "no-op"

    def __init__(self, *, views_px: tuple[int, int] = (480, 640)) -> None:
        self.views_px = views_px

    def connect(self) -> None:
        pass

    def close(self) -> None:
        pass

    @property
    def workspace(self) -> Box:
        return Box(lower=np.array([0.30, -0.32, 0.01]), upper=np.array([0.68, 0.32, 0.40]))

    @property
    def home_position_m(self) -> np.ndarray:
        return np.array([0.30689, 0.0, 0.48528])

    @property
    def camera(self) -> Camera | None:
        return None

    def reset(self, *, seed: int | None, scene: Scene | None) -> None:
        pass

    def home(self) -> None:
        pass

    def execute(self, plan: Plan, *, render: bool, waypoint_frames: bool, **_: Any) -> RolloutResult:
        m = len(plan)
        h, w = self.views_px
        return RolloutResult(
            ee_positions_m=plan.positions_m,
            object_positions_m=np.zeros((m, 3)),
            holding=np.zeros(m, dtype=bool),
            object_start_m=np.zeros(3),
            object_final_m=np.zeros(3),
            object_upright=True,
            waypoint_rgb=np.zeros((m, h, w, 3), np.uint8) if waypoint_frames else None,
            waypoint_depth_m=np.ones((m, h, w), np.float32) if waypoint_frames else None,
        )

    def stop(self) -> None:
        pass


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _median_ms(fn: Any, n: int) -> float:
    for _ in range(min(50, n)):
        fn()
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1000


def measure(n: int) -> dict[str, float]:
    port = _free_port()
    cfg = load_host_config(EXAMPLE)
    cfg = cfg.model_copy(update={"zenoh": cfg.zenoh.model_copy(update={"listen": (f"tcp/127.0.0.1:{port}",)})})
    out: dict[str, float] = {}
    with RobotHost(cfg, backend=NoOpBackend()) as host, ZenohRobot(connect=(f"tcp/127.0.0.1:{port}",)) as robot:
        assert host.config.name == robot.config.robot_name
        # a bare zenoh query to a queryable that answers b"" in a session of its own, for scale
        echo_ep = f"tcp/127.0.0.1:{_free_port()}"
        echo_host = open_session(ZenohSettings(listen=(echo_ep,)))
        bare = echo_host.declare_queryable("bench/echo", lambda q: q.reply(q.key_expr, b""))
        echo_client = open_session(ZenohSettings(connect=(echo_ep,)))
        time.sleep(0.3)
        out["bare_zenoh_query_ms"] = _median_ms(lambda: list(echo_client.get("bench/echo", timeout=2.0)), n)
        out["state_ms"] = _median_ms(robot.state, n)
        plan = Plan(
            positions_m=np.array([[0.35, 0.2, 0.3], [0.6, 0.2, 0.05], [0.6, 0.2, 0.2]]),
            gripper=np.array([0.0, 1.0, 1.0]),
            index=np.arange(3),
        )
        out["validate_noop_execute_ms"] = _median_ms(lambda: robot.execute(plan), n)
        many = Plan(
            positions_m=np.tile([[0.35, 0.2, 0.3], [0.36, 0.2, 0.3]], (15, 1)),
            gripper=np.zeros(30),
            index=np.arange(30),
        )
        frames_ms = _median_ms(lambda: robot.execute(many, waypoint_frames=True), max(5, n // 100))
        out["rgbd_640x480_frames_per_s"] = 30 / (frames_ms / 1000)
        bare.undeclare()
        echo_client.close()
        echo_host.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=2000, help="round trips per figure (median)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    figures = measure(args.n)
    if args.json:
        print(json.dumps(figures, sort_keys=True))
    else:
        for k, v in figures.items():
            print(f"{k:30s} {v:10.3f}")


if __name__ == "__main__":
    main()
