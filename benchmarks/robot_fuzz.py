"""10,000 hostile requests against a sim robot host over zenoh on loopback (``viewil_robot.fuzz.fuzz_host``).

    .venv/bin/python benchmarks/robot_fuzz.py [--n 10000] [--seed 0] [--moving-every 500]

The host paces its sim backend to real time, so that every ``--moving-every`` requests the fuzzer's legitimate motion
moves while it sends a second execute, a home and a reset (busy), hostile stops (invalid; the motion goes on), more
hostile requests, then a valid stop that must stop it. Prints one JSON line: requests sent, answered as expected,
answered otherwise (by family, with examples), legitimate motions and how many a stop stopped, plans that reached the
backend (must equal the motions: none of the hostile requests is a plan inside the limits) and whether the host
still answers a state request afterwards.
"""

from __future__ import annotations

import argparse
import json
import socket

import numpy as np
from viewil_robot import RobotHost, SimBackend, load_host_config
from viewil_robot.config import ZenohSettings
from viewil_robot.fuzz import fuzz_host
from viewil_robot.limits import Zone
from viewil_robot.transport import open_session

from view_core.model import Plan

#: ~7 s of paced motion: four crossings of the workspace, clear of the post
MOTION = Plan(
    positions_m=np.array([[0.35, 0.28, 0.35], [0.62, -0.28, 0.35], [0.35, 0.28, 0.35], [0.62, -0.28, 0.35]]),
    gripper=np.zeros(4),
    index=np.arange(4),
)


class CountingSim(SimBackend):
    """The sim backend, counting the plans that reach it."""

    plans = 0

    def execute(self, plan, **kwargs):  # type: ignore[no-untyped-def]
        self.plans += 1
        return super().execute(plan, **kwargs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--moving-every", type=int, default=500, help="a motion episode every this many requests")
    args = parser.parse_args()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cfg = load_host_config("examples/robot/host-sim.toml")
    post = Zone(name="post", lower_m=(0.60, 0.25, 0.01), upper_m=(0.68, 0.32, 0.40))
    cfg = cfg.model_copy(
        update={
            "zenoh": cfg.zenoh.model_copy(update={"listen": (f"tcp/127.0.0.1:{port}",)}),
            "limits": cfg.limits.model_copy(update={"forbidden_zones": (*cfg.limits.forbidden_zones, post)}),
            "backend": cfg.backend.model_copy(update={"pace_real_time": True}),
        }
    )
    backend = CountingSim(cfg.backend)
    with RobotHost(cfg, backend=backend) as host:
        session = open_session(ZenohSettings(connect=(f"tcp/127.0.0.1:{port}",)))
        try:
            report = fuzz_host(
                session,
                cfg.name,
                cfg.limits,
                seed=args.seed,
                n=args.n,
                motion_plan=MOTION,
                home_m=host.backend.home_position_m,
                moving_every=args.moving_every,
            )
        finally:
            session.close()
    out = report.as_dict()
    out["plans_reaching_backend"] = backend.plans
    out["only_legitimate_plans_moved"] = backend.plans == report.motions
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()
