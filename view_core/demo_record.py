"""``viewil demo record``: a simulated human demonstration recorded by a robot plugin that can render one.

``HumanDemoRecorder`` is an optional interface a Robot plugin may also implement (the ``pybullet-panda`` world
does): ``record_human(HumanDemo(task=...), out_dir)`` writes a ``viewil-rgbd`` recording of a demonstrator's hand
doing the task among ``clutter`` distractors, plus ``scene.json`` and ``truth.json`` beside it, and returns the
folder. The core names no plugin: ``record`` creates the robot through the Registry and checks that it implements
this interface.

``add_parser(sub)`` adds ``demo record --task {pick,push,move,sequence} [--clutter N] [--seed S] [--fps 20]
[--width 640 --height 480] [--robot pybullet-panda] [--renderer auto] [--workers N] [--labels] --out DIR`` to the main
parser.
"""

from __future__ import annotations

import argparse
import sys
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from view_core.cli_args import int_arg
from view_core.config import MAX_CLUTTER
from view_core.errors import PluginInterfaceError
from view_core.interfaces import Robot
from view_core.registry import Registry

__all__ = ["HumanDemo", "HumanDemoRecorder", "HumanTask", "HUMAN_TASKS", "record", "add_parser"]

HumanTask = Literal["pick", "push", "move", "sequence"]
HUMAN_TASKS: tuple[HumanTask, ...] = ("pick", "push", "move", "sequence")
#: bounds of the command's arguments
MAX_SEED = 2**63 - 1
MAX_IMAGE_PX = 4096


@dataclass(frozen=True, kw_only=True)
class HumanDemo:
    """What to record: ``task`` (pick, push, move, or sequence: move A then move B) with ``clutter`` distractor
    objects; ``seed``: the same seed gives the same scene, motion and truth; ``fps``: frames per second;
    ``width_px``, ``height_px``: image size; ``renderer``: "auto" (the fastest that loads), or a plugin's own names;
    ``workers``: processes that draw the frames (None: the recorder decides, e.g. one per core; 1: no helper
    process). The recording does not depend on it (a cache must not key on it). ``labels``: also write the
    simulator's segmentation stream, which only the ``sim-truth`` detectors read (ablations); off, a recording
    carries what a camera gives, and drawing it costs ~15% less CPU (docs/decisions.md#demo_record.labels).
    """

    task: HumanTask
    clutter: int = 0
    seed: int = 0
    fps: float = 20.0
    width_px: int = 640
    height_px: int = 480
    renderer: str = "auto"
    workers: int | None = None
    labels: bool = False


class HumanDemoRecorder(ABC):
    """A robot (usually a simulator) that can record a human demonstration video of a task."""

    @abstractmethod
    def record_human(self, demo: HumanDemo, out_dir: str | Path) -> Path:
        """Record ``demo`` into the new folder ``out_dir``; returns it, holding the recording, ``scene.json`` and
        ``truth.json``.
        """

    def recording_signature(self) -> str:
        """What identifies this recorder's output besides the request (its code, its assets): a recording cache
        keyed by it never serves a recording made by an older recorder. By default the class's qualified name.
        """
        return f"{type(self).__module__}.{type(self).__qualname__}"


def record(
    demo: HumanDemo,
    out_dir: str | Path,
    *,
    robot: str = "pybullet-panda",
    registry: Registry | None = None,
) -> Path:
    """Create ``robot`` through the Registry and have it record ``task`` (``HumanDemoRecorder.record_human``)."""
    reg = registry if registry is not None else Registry()
    instance = reg.create(Robot, robot)
    try:
        if not isinstance(instance, HumanDemoRecorder):
            raise PluginInterfaceError(
                f"robot {robot!r} cannot record human demonstrations: {type(instance).__name__} does not implement "
                "view_core.demo_record.HumanDemoRecorder (record_human)",
                group="robots",
                name=robot,
                available=reg.names(Robot),
            )
        return instance.record_human(demo, out_dir)
    finally:
        instance.close()


def _cmd_record(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    demo = HumanDemo(
        task=args.task,
        clutter=args.clutter,
        seed=args.seed,
        fps=args.fps,
        width_px=args.width,
        height_px=args.height,
        renderer=args.renderer,
        workers=args.workers,
        labels=args.labels,
    )
    out = record(demo, args.out, robot=args.robot)
    from view_core.recording import open_recording

    n = len(open_recording(out))
    wall = time.perf_counter() - t0
    sys.stderr.write(f"recorded {n} frames to {out} in {wall:.1f} s ({n / wall:.1f} frames/s)\n")
    sys.stdout.write(f"{out}\n")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``demo`` and its ``record`` sub-command to the main parser's subparsers ``sub``."""
    demo = sub.add_parser("demo", help="simulated human demonstrations")
    dsub = demo.add_subparsers(dest="demo_command", required=True)
    rec = dsub.add_parser(
        "record", help="render a gloved hand doing a task, with distractors: a recording, scene.json, truth.json"
    )
    rec.add_argument("--task", choices=list(HUMAN_TASKS), required=True, help="sequence: move A, then move B")
    rec.add_argument(
        "--clutter", type=int_arg(0, MAX_CLUTTER), default=0, help=f"distractor objects, 0-{MAX_CLUTTER} (default 0)"
    )
    rec.add_argument("--seed", type=int_arg(0, MAX_SEED), default=0, help="scene and motion seed (default 0)")
    rec.add_argument(
        "--fps", type=int_arg(10, 60), default=20, help="frames per second, dividing 240 (default 20; 24, 30)"
    )
    rec.add_argument("--width", type=int_arg(16, MAX_IMAGE_PX), default=640, help="image width, pixels (640)")
    rec.add_argument("--height", type=int_arg(12, MAX_IMAGE_PX), default=480, help="image height, pixels (480)")
    rec.add_argument("--robot", default="pybullet-panda", help="a robot plugin implementing HumanDemoRecorder")
    rec.add_argument(
        "--renderer", default="auto", help="auto (EGL where it loads, else tiny with a warning), egl or tiny"
    )
    rec.add_argument(
        "--workers",
        type=int_arg(1, 256),
        default=None,
        help="processes that draw the frames (default: one per available core where the recording is long enough)",
    )
    rec.add_argument(
        "--labels",
        action="store_true",
        help="also write the simulator's segmentation (for the sim-truth detectors' ablations; ~15%% more CPU)",
    )
    rec.add_argument("--out", required=True, help="the new folder to write the recording into")
    rec.set_defaults(func=_cmd_record)
