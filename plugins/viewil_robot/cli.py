"""``viewil robot-host``: the ``viewil.commands`` entry point ``robot-host`` adds this subcommand to ``viewil``."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_parser"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``robot-host --config FILE`` to ``viewil``'s subcommands (zenoh is imported only when it runs)."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "robot-host",
        help="serve one robot (a simulated one, or an arm) over zenoh for `--robot ur10-zenoh` clients",
    )
    parser.add_argument(
        "--config", required=True, metavar="TOML", help="the host's config (examples/robot/host-sim.toml)"
    )
    parser.add_argument("--verbose", action="store_true", help="log every command and stop")
    parser.set_defaults(func=_run)
    return parser


def _run(args: argparse.Namespace) -> int:
    from viewil_robot.host import run

    return run(args)
