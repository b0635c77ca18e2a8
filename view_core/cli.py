"""The ``viewil`` command line: plugins, learn, bench (and campaign / report, see ``view_core.campaign_cli``)."""

from __future__ import annotations

import argparse
import importlib.metadata as md
import json
import os
import sys
from collections.abc import Sequence
from typing import Any, NoReturn, cast

from pydantic import ValidationError

from view_core.cli_args import int_arg, plugin_params, real_arg
from view_core.errors import ViewilError
from view_core.model import RewardUnit

__all__ = ["main", "build_parser"]

#: the largest seed a command takes (seeds are stored as signed 64-bit integers)
MAX_SEED = 2**63 - 1
#: bounds of ``viewil bench``
MAX_BENCH_ROLLOUTS = 100_000
MAX_BENCH_TRIALS = 10_000


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (exit status 2), naming the command and the argument."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _json_line(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, sort_keys=True) + "\n")
    sys.stdout.flush()


def _robot_params(args: argparse.Namespace) -> dict[str, Any]:
    """The robot's parameters from --robot-config, --run-dir and --resume; a flag the robot's parameters have no
    field for (pybullet-panda stores no run and reads no config file) is refused here by its flag's name.
    """
    params: dict[str, Any] = {}
    if args.robot_config:
        params["robot_config"] = args.robot_config
    if args.resume and not args.run_dir:
        args.parser.error("--resume needs --run-dir, the run to continue")
    if args.run_dir:
        params["run_dir"] = args.run_dir
        params["resume"] = bool(args.resume)
    if params:
        from view_core.registry import Registry

        model = Registry().params_model("robots", args.robot)
        for flag, field in (("--robot-config", "robot_config"), ("--run-dir", "run_dir")):
            if field in params and model is not None and field not in model.model_fields:
                args.parser.error(
                    f"{flag}: robot {args.robot!r} takes no {field} (a robot that does: ur10-zenoh, over Zenoh)"
                )
    return params


def _cmd_learn(args: argparse.Namespace) -> int:
    from view_core.config import LearnConfig
    from view_core.learn import RolloutRecord, run_trial

    video: dict[str, Any] = {}
    task = args.task
    if args.video is not None:
        from view_core.video_prior import recording_task

        shown = recording_task(args.video)
        if task is None:
            task = shown
        video = {
            "prior": args.prior or "video",
            "video": args.video,
            "hand_detector": args.hand_detector,
            "object_detector": args.object_detector,
            "hand_detector_params": plugin_params("--hand-detector-params", args.hand_detector_params),
            "object_detector_params": plugin_params("--object-detector-params", args.object_detector_params),
        }
    elif args.prior not in (None, "scripted"):
        video = {"prior": args.prior, "clutter": args.clutter}
    if task is None:
        args.parser.error("the following arguments are required: --task (or --video DIR, whose scene.json names it)")
    from_video = bool(video)
    reward: str | None = "px" if args.reward == "pixels" else args.reward
    observer: str | None = args.observer
    if from_video:  # from a recording alone: the pixel reward is the robot camera's
        observer = observer or ("camera" if reward == "px" else "state")
        reward = reward or ("px" if observer == "camera" else "m")
    config = LearnConfig(
        task=task,
        robot=args.robot,
        robot_params=_robot_params(args),
        observer="camera" if observer == "camera" else "state",
        compressor=args.compressor,
        explorer=args.explorer,
        reward_unit=cast(RewardUnit, reward or "px"),
        noise_model=args.noise_model or ("none" if from_video else "gaussian"),
        noise_std_m=args.noise if args.noise is not None else (0.0 if from_video else 0.15),
        object_noise_std_m=0.0 if from_video else 0.01,
        budget=args.budget,
        residual=args.residual,
        residual_path=args.residual_path,
        **video,
    )
    from rich.console import Console

    console = Console(stderr=True)

    def show(rec: RolloutRecord) -> None:
        flag = "[green]success[/green]" if rec.physics_success else ""
        console.print(
            f"rollout {rec.index + 1:3d}  subtask {rec.subtask}  {rec.phase:5s}  reward {rec.score:8.1f}"
            f"  holding {'yes' if rec.holding_grasp else 'no ':3s}  {rec.wall_s * 1000:5.0f} ms {flag}",
            highlight=False,
        )

    result = run_trial(config, args.seed, on_rollout=None if args.quiet else show)
    summary = result.summary()
    console.print(
        f"[bold]{config.task}[/bold] seed {args.seed}: "
        + ("[green]success[/green]" if result.success else "[red]failure[/red]")
        + f" after {result.rollouts} rollouts ({result.grasp_rollouts} grasp, {result.task_rollouts} task),"
        f" {result.waypoints} waypoints, {result.wall_s:.2f} s — {result.physics_reason}",
        highlight=False,
    )
    if args.json:
        _json_line(summary)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from view_core.bench import print_table, run_bench

    rows = run_bench(robot=args.robot, rollouts=args.rollouts, trials=args.trials, seed=args.seed)
    if args.json:
        _json_line(rows)
    else:
        print_table(rows)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from view_core.config import MAX_BUDGET, MAX_CLUTTER, MAX_NOISE_STD_M

    parser = _Parser(prog="viewil", description="VIEW: visual imitation learning with waypoints")
    sub = parser.add_subparsers(dest="command", required=True)

    from view_core.demo_record import add_parser as add_demo_parser
    from view_core.plugins_cli import add_parser as add_plugins_parser
    from view_core.prior_cli import add_parser as add_prior_parser

    add_plugins_parser(sub)
    add_demo_parser(sub)
    add_prior_parser(sub)

    learn = sub.add_parser(
        "learn", help="learn one task from one demonstration: the robot's own (simulated) or a video of a person"
    )
    learn.add_argument(
        "--task", choices=["pick", "push", "move"], default=None, help="required unless --video names the task"
    )
    learn.add_argument(
        "--video",
        default=None,
        metavar="DIR",
        help="learn from this recording (viewil demo record writes one): the prior is extracted from its frames, "
        "the simulated robot is reset to its scene.json; the defaults become --reward m, --noise-model none",
    )
    learn.add_argument(
        "--prior",
        choices=["scripted", "video", "video-truth"],
        default=None,
        help="scripted (default without --video), video (default with it) or video-truth (the recording's ground "
        "truth as the prior: the baseline); video or video-truth without --video record the seed's own video",
    )
    learn.add_argument(
        "--clutter",
        type=int_arg(0, MAX_CLUTTER),
        default=0,
        help="distractors in the trial's own recording (--prior video without --video)",
    )
    learn.add_argument("--hand-detector", default="marker", help="hand detector plugin of a video prior (marker)")
    learn.add_argument("--object-detector", default="color", help="object detector plugin of a video prior (color)")
    learn.add_argument("--hand-detector-params", metavar="JSON", help="its parameters, a JSON object")
    learn.add_argument("--object-detector-params", metavar="JSON", help="its parameters, a JSON object")
    learn.add_argument(
        "--noise",
        type=real_arg(0.0, MAX_NOISE_STD_M),
        default=None,
        help=f"Gaussian prior noise sigma, metres, in [0, {MAX_NOISE_STD_M:g}] (default 0.15; 0 with --video)",
    )
    learn.add_argument(
        "--noise-model", choices=["none", "gaussian", "tanh"], default=None, help="gaussian (none with --video)"
    )
    learn.add_argument("--seed", type=int_arg(0, MAX_SEED), default=0, help="trial seed, >= 0 (default 0)")
    learn.add_argument(
        "--budget",
        type=int_arg(1, MAX_BUDGET),
        default=100,
        help=f"rollouts in total, in [1, {MAX_BUDGET:,}] (default 100)",
    )
    learn.add_argument("--compressor", default="squishe")
    learn.add_argument(
        "--explorer", default="viewil", help="viewil (default: viewil's method) or view (VIEW as published), ..."
    )
    learn.add_argument(
        "--reward",
        choices=["px", "pixels", "m"],
        default=None,
        help="reward in camera pixels (px or pixels; the default) or metres, the 3-D object distance of the paper's "
        "simulations (the default with --video, unless --observer camera); with --video, pixels means the robot "
        "camera's (--observer camera)",
    )
    learn.add_argument("--robot", default="pybullet-panda", help="robot plugin (pybullet-panda; ur10-zenoh)")
    learn.add_argument(
        "--robot-config", default=None, metavar="TOML", help="the robot's config file (ur10-zenoh: a client.toml)"
    )
    learn.add_argument(
        "--run-dir",
        default=None,
        metavar="DIR",
        help="store every executed rollout here, so that an interrupted real-robot run can be resumed (ur10-zenoh)",
    )
    learn.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --run-dir: its stored rollouts are replayed without moving the arm, with the "
        "same arguments and seed as the run it continues",
    )
    learn.add_argument(
        "--observer",
        choices=["state", "camera"],
        default=None,
        help="state: the simulator's object state (the default, except with --video --reward pixels); camera: the "
        "robot's own RGB-D views at the waypoints through --object-detector (pixel reward, depth, a vision grasp "
        "check)",
    )
    learn.add_argument("--residual", default=None, help="residual plugin name (needs --residual-path)")
    learn.add_argument("--residual-path", default=None)
    learn.add_argument("--json", action="store_true", help="end with one JSON line of the summary")
    learn.add_argument("--quiet", action="store_true", help="no per-rollout progress")
    learn.set_defaults(func=_cmd_learn, parser=learn)

    bench = sub.add_parser("bench", help="rollout and trial timings of a simulated robot")
    bench.add_argument("--robot", default="pybullet-panda")
    bench.add_argument(
        "--rollouts", type=int_arg(1, MAX_BENCH_ROLLOUTS), default=30, help="rollouts timed per task (default 30)"
    )
    bench.add_argument(
        "--trials", type=int_arg(1, MAX_BENCH_TRIALS), default=5, help="learn trials timed per task (default 5)"
    )
    bench.add_argument(
        "--seed", type=int_arg(0, MAX_SEED - MAX_BENCH_TRIALS), default=0, help="first seed (trials use seed + i)"
    )
    bench.add_argument("--json", action="store_true")
    bench.set_defaults(func=_cmd_bench)

    try:
        from view_core.campaign_cli import add_parsers
    except ImportError:  # pragma: no cover - the campaign module is part of the package; this guards partial installs
        pass
    else:
        add_parsers(sub)
    _add_plugin_commands(sub)
    return parser


def _add_plugin_commands(sub: Any) -> None:
    """Sub-commands from the ``viewil.commands`` entry points (``add_parser(subparsers)`` functions, e.g. the robot
    host's ``robot-host``); one that fails to load becomes a command that says why, never breaking the others.
    """
    for ep in md.entry_points(group="viewil.commands"):
        try:
            ep.load()(sub)
        except Exception as exc:  # a broken third-party command must not break viewil
            why = f"{type(exc).__name__}: {exc}"
            if isinstance(exc, ModuleNotFoundError) and (exc.name or "").split(".")[0] in ("zenoh", "msgpack"):
                why += "; install it with: pip install 'viewil[host]'"
            try:
                broken = sub.add_parser(ep.name, help=f"(unavailable: {why})")
            except argparse.ArgumentError:
                continue  # it registered its name before failing: its own parser stands
            broken.set_defaults(func=lambda _args, name=ep.name, why=why: _unavailable(name, why))


def _unavailable(name: str, why: str) -> int:
    sys.stderr.write(f"viewil: command {name!r} is unavailable: {why}\n")
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"])
        sys.stderr.write(f"viewil: invalid configuration: {loc}: {first['msg']}\n")
        return 2
    except (ViewilError, OSError) as exc:  # bad input or a missing/unreadable file: one line, no traceback
        sys.stderr.write(f"viewil: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("viewil: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
