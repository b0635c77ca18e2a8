"""``viewil plugins list | check | new``, added to the main parser by ``add_parser``.

``list`` shows every group's plugins and the broken ones (``--json``: with each plugin's parameter JSON schema);
``check [GROUP [NAME]]`` runs the conformance checkers of ``view_core.testing`` on installed plugins and exits 1
when a rule fails; ``new GROUP NAME [--out DIR]`` writes a plugin package that passes its checker.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from view_core.testing.results import CheckReport

__all__ = ["add_parser"]


def _json_line(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, sort_keys=True) + "\n")
    sys.stdout.flush()


def _cmd_list(args: argparse.Namespace) -> int:
    from view_core.registry import Registry

    report = Registry().report(schemas=args.json)
    if args.json:
        _json_line(report)
        return 0
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    table = Table(title="viewil plugins")
    table.add_column("group")
    table.add_column("plugins")
    for family, names in report["plugins"].items():
        table.add_row(f"viewil.{family}", ", ".join(names) or "-")
    console = Console(soft_wrap=True)
    console.print(table)
    for family, broken in report["broken"].items():
        for name, err in broken.items():
            console.print(Text.assemble(("broken", "red"), f" viewil.{family}:{name}: {err}"))
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.text import Text

    from view_core.registry import Registry
    from view_core.testing import check_plugin

    registry = Registry()
    if args.group is None:
        targets = [(family, name) for family in registry.families() for name in registry.names(family)]
    elif args.name is None:  # names() refuses an unknown group, naming the closest one
        targets = [(args.group, name) for name in registry.names(args.group)]
    else:
        targets = [(args.group, args.name)]
    console = Console(soft_wrap=True, highlight=False, stderr=args.json)
    if not targets:
        where = "any group" if args.group is None else f"viewil.{args.group.removeprefix('viewil.')}"
        console.print(f"no plugins registered in {where}; nothing to check")
    reports: list[CheckReport] = []
    for family, name in targets:
        report = check_plugin(registry, family, name)
        reports.append(report)
        if not args.json:
            _show(console, report, verbose=args.verbose)
    failed = [r for r in reports if not r.ok]
    if args.json:
        _json_line({"ok": not failed, "reports": [r.to_dict() for r in reports]})
    elif reports:
        unbuilt = sum(1 for r in reports if r.ok and any(x.rule == "construct" and x.skipped for x in r.results))
        summary = (
            f"{len(reports)} plugin(s) checked: {len(reports) - len(failed) - unbuilt} passed, {len(failed)} failed"
            + (f", {unbuilt} not built (an optional package is missing)" if unbuilt else "")
        )
        console.print(Text(summary, style="bold red" if failed else "bold green"))
    return 1 if failed else 0


def _show(console: Any, report: CheckReport, *, verbose: bool) -> None:
    """One line per plugin, then one per failed rule (with ``verbose``, per rule) with its reason."""
    from rich.text import Text

    n = len(report.results)
    unbuilt = [r for r in report.results if r.rule == "construct" and r.skipped]
    if report.ok and unbuilt:  # an optional package is missing: nothing was checked, and that is not a failure
        console.print(Text.assemble(("SKIP", "bold yellow"), f" {report.subject}: {unbuilt[0].reason}"))
        return
    if report.ok:
        skipped = sum(r.skipped for r in report.results)
        note = f" ({skipped} skipped)" if skipped else ""
        console.print(Text.assemble(("PASS", "bold green"), f" {report.subject}: {n} rules passed{note}"))
    else:
        failed = len(report.failures)
        console.print(Text.assemble(("FAIL", "bold red"), f" {report.subject}: {failed} of {n} rules failed"))
    for r in report.results:
        if not r.passed:
            console.print(Text.assemble("  ", ("failed", "red"), f" {r.rule}: {r.reason}"))
        elif verbose and r.skipped:
            console.print(Text.assemble("  ", ("skipped", "yellow"), f" {r.rule}: {r.reason}"))
        elif verbose:
            console.print(Text.assemble("  ", ("passed", "green"), f" {r.rule}"))


def _cmd_new(args: argparse.Namespace) -> int:
    from rich.console import Console

    from view_core.testing.scaffold import new_plugin

    root = new_plugin(args.group, args.name, args.out)
    console = Console(soft_wrap=True, highlight=False)
    console.print(f"wrote {root}")
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        console.print(f"  {path.relative_to(root)}")
    console.print(
        f"next: cd {root} && pip install -e '.[dev]' && pytest && viewil plugins check "
        f"{args.group.removeprefix('viewil.')} {args.name}",
        markup=False,
    )
    return 0


def add_parser(sub: Any) -> None:
    """Add ``plugins`` and its sub-commands to the main parser's subparsers ``sub``."""
    plugins = sub.add_parser("plugins", help="list, check and create plugins")
    psub = plugins.add_subparsers(dest="plugins_command", required=True)

    plist = psub.add_parser("list", help="group -> names, and broken plugins with their error")
    plist.add_argument("--json", action="store_true", help="one JSON line, with each plugin's parameter schema")
    plist.set_defaults(func=_cmd_list)

    pcheck = psub.add_parser(
        "check", help="run the conformance checkers on installed plugins (exit status 1 when a rule fails)"
    )
    pcheck.add_argument("group", nargs="?", help="only this group (e.g. compressors); default: every group")
    pcheck.add_argument("name", nargs="?", help="only this plugin of the group")
    pcheck.add_argument("--verbose", "-v", action="store_true", help="list the rules that passed or were skipped too")
    pcheck.add_argument("--json", action="store_true", help="one JSON line with every report")
    pcheck.set_defaults(func=_cmd_check)

    pnew = psub.add_parser("new", help="write a working plugin package skeleton that passes its checker")
    pnew.add_argument("group", help="the plugin group, e.g. compressors, explorers, robots")
    pnew.add_argument("name", help="the plugin's name: a lowercase slug such as every-third")
    pnew.add_argument("--out", default=".", help="the directory to create the package NAME in (default: .)")
    pnew.set_defaults(func=_cmd_new)
