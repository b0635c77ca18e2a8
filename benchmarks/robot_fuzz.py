"""10,000 hostile requests against a sim robot host over zenoh on loopback (``viewil_robot.fuzz``).

    .venv/bin/python benchmarks/robot_fuzz.py [--n 10000] [--seed 0]

Prints one JSON line: requests sent, answered with the expected error code, answered otherwise (each listed by family),
plans that reached the backend (must be 0: none of the requests is a plan inside the limits) and whether the host still
answers a state request afterwards.
"""

from __future__ import annotations

import argparse
import json
import socket
import time
from collections import Counter

from viewil_robot import RobotHost, SimBackend, load_host_config, wire
from viewil_robot.config import ZenohSettings
from viewil_robot.fuzz import hostile_requests
from viewil_robot.limits import Zone
from viewil_robot.transport import key, open_session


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
        }
    )
    backend = CountingSim(cfg.backend)
    wrong: Counter[str] = Counter()
    families: Counter[str] = Counter()
    t0 = time.perf_counter()
    with RobotHost(cfg, backend=backend):
        session = open_session(ZenohSettings(connect=(f"tcp/127.0.0.1:{port}",)))
        for h in hostile_requests(cfg.limits, seed=args.seed, n=args.n):
            families[h.family] += 1
            replies = list(session.get(key("sim", h.kind), payload=h.payload, timeout=10.0))
            r = replies[0] if len(replies) == 1 else None
            data = None if r is None or r.err is None else r.err.payload.to_bytes()
            msg = None if data is None else wire.decode_reply(data, h.kind)
            if not (isinstance(msg, wire.ErrorReply) and msg.code == h.expect):
                wrong[h.family] += 1
        state = list(session.get(key("sim", "state"), payload=wire.pack("state"), timeout=10.0))
        alive = len(state) == 1 and state[0].ok is not None
        session.close()
    print(
        json.dumps(
            {
                "sent": args.n,
                "expected_errors": args.n - sum(wrong.values()),
                "unexpected": dict(wrong),
                "plans_reaching_backend": backend.plans,
                "host_still_answers": alive,
                "families": len(families),
                "wall_s": round(time.perf_counter() - t0, 2),
            },
            sort_keys=True,
        )
    )


if __name__ == "__main__":
    main()
