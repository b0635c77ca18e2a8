"""A helper process of ``viewil demo record``: ``python -m viewil_sim.render_worker FD`` (``human_render.RenderPool``).

It reads ``{"setup": ...}`` from stdin (the configuration, the request and the workspace as JSON), plans the same
demonstration and builds the same world as the simulating process (``viewil_sim.human``), warms its renderer up,
and reports ``{"ready": key}`` (``human_render.world_key``) on the pipe FD. Then, for each ``{"chunk": ...}`` it
reads, it draws those frames from their pose vectors into ``PARTS/NNNNN/`` and reports ``{"done": index}``, until
``{"stop": true}`` or the end of stdin. A failure is reported as ``{"error": reason, "frame": i or null}`` and ends
the process with code 1. Its pybullet client is closed and its EGL plugin unloaded on the way out, whatever
happened.
"""

from __future__ import annotations

import json
import os
import sys
from typing import IO, Any

import numpy as np

__all__ = ["main"]


def _send(channel: IO[str], message: dict[str, Any]) -> None:
    channel.write(json.dumps(message, allow_nan=False) + "\n")
    channel.flush()


def _serve(channel: IO[str]) -> None:
    from pathlib import Path

    from view_core.model import Box
    from viewil_sim.config import SimConfig
    from viewil_sim.human import HumanWorld, make_rig, plan_demo
    from viewil_sim.human_render import Chunk, world_key, write_chunk

    first = sys.stdin.readline()
    if not first:
        raise RuntimeError("stdin closed before the setup message")
    setup = json.loads(first)["setup"]
    cfg = SimConfig.model_validate_json(setup["config"])
    request = setup["request"]
    workspace = Box(lower=np.asarray(setup["workspace"]["lower"]), upper=np.asarray(setup["workspace"]["upper"]))
    rig = make_rig(cfg, request["width_px"], request["height_px"])
    demo = plan_demo(
        request["task"], cfg, clutter=request["clutter"], workspace=workspace, camera=rig.camera, seed=request["seed"]
    )
    parts = Path(setup["parts"])
    world = HumanWorld(cfg, rig, demo, request["renderer"], labels=bool(request["labels"]))
    try:
        world.grabber.warm_up()  # now, while the simulating process still simulates
        _send(channel, {"ready": world_key(world, fingerprint=demo.fingerprint(), config_json=cfg.model_dump_json())})
        provenance: dict[str, Any] | None = None
        for line in sys.stdin:
            message = json.loads(line)
            if "stop" in message:
                break
            if "begin" in message:
                provenance = dict(message["begin"]["provenance"])
            elif "chunk" in message:
                if provenance is None:
                    raise RuntimeError("a chunk came before the begin message")
                chunk = Chunk.from_json(message["chunk"])
                write_chunk(world, chunk, parts=parts, provenance=provenance)
                _send(channel, {"done": chunk.index})
            else:
                raise RuntimeError(f"unknown message {sorted(message)}")
    finally:
        world.close()


def main(argv: list[str] | None = None) -> int:
    """Serve one recording's chunks (module docstring); 0 when stopped cleanly, 1 after a failure."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or not args[0].isdigit():
        sys.stderr.write("usage: python -m viewil_sim.render_worker FD (started by viewil_sim.human_render)\n")
        return 2
    with os.fdopen(int(args[0]), "w", encoding="utf-8") as channel:
        try:
            _serve(channel)
        except BaseException as exc:
            from viewil_sim.human_render import FrameFailed

            if isinstance(exc, FrameFailed):
                message = {"error": exc.reason, "frame": exc.frame}
            else:
                message = {"error": f"{type(exc).__name__}: {exc}", "frame": None}
            try:
                _send(channel, message)
            except OSError:
                pass
            if not isinstance(exc, Exception):
                raise
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
