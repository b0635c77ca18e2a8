"""Tests of ``viewil plugins list | check | new`` and of the README's plugin table."""

from __future__ import annotations

import importlib.metadata as md
import importlib.util
import json
import re
import sys
import tomllib
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from plugin_fakes import EP
from pydantic import Field

from view_core.cli import main
from view_core.interfaces import GROUPS, Compressor
from view_core.params import Params, parse_params
from view_core.registry import Registry
from view_core.testing import check_plugin

ROOT = Path(__file__).resolve().parents[2]


class EveryParams(Params):
    every_samples: int = Field(2, ge=1, le=100, description="keep every this many samples")


class Every(Compressor):
    Params: ClassVar[type[Params]] = EveryParams

    def __init__(self, **params: Any) -> None:
        self.params = parse_params("Every", EveryParams, params)

    def compress(self, trajectory):
        return np.arange(0, len(trajectory), self.params.every_samples, dtype=np.int64)


class Shuffled(Every):
    def compress(self, trajectory):
        return super().compress(trajectory)[::-1].copy()


@pytest.fixture
def installed(monkeypatch):
    """Only two compressors are installed: 'every' (conforming) and 'shuffled' (indices out of order)."""
    plugins = {"viewil.compressors": [EP("every", Every), EP("shuffled", Shuffled)]}
    monkeypatch.setattr(md, "entry_points", lambda group: plugins.get(group, []))
    return plugins


def run(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


# plugins check ----------------------------------------------------------------------------------------------------
def test_check_passes_a_conforming_plugin(installed, capsys):
    rc, out, _ = run(capsys, "plugins", "check", "compressors", "every")
    assert rc == 0
    assert "PASS compressors:every" in out and "1 plugin(s) checked: 1 passed, 0 failed" in out


def test_check_fails_with_the_rule_and_reason(installed, capsys):
    rc, out, _ = run(capsys, "plugins", "check", "compressors", "shuffled")
    assert rc == 1
    assert "FAIL compressors:shuffled" in out
    assert "failed indices.contract: still: indices are not strictly increasing: [8, 6, 4, 2, 0]" in out


class NeedsExtra(Every):
    """Imports its optional package when built, as the mediapipe detector does."""

    def __init__(self, **params: Any) -> None:
        from view_core.errors import PluginLoadError

        raise PluginLoadError(
            "needs the frobnicate package; install it with: pip install 'viewil[frob]'", group="compressors", name="x"
        )


def test_check_skips_a_plugin_whose_optional_package_is_missing_saying_what_to_install(monkeypatch, capsys):
    plugins = {"viewil.compressors": [EP("every", Every), EP("needs-extra", NeedsExtra)]}
    monkeypatch.setattr(md, "entry_points", lambda group: plugins.get(group, []))
    rc, out, _ = run(capsys, "plugins", "check", "compressors")
    assert rc == 0  # not a contract failure: nothing could be checked
    assert "SKIP compressors:needs-extra: not checked: needs the frobnicate package" in out
    assert "pip install 'viewil[frob]'" in out
    assert "2 plugin(s) checked: 1 passed, 0 failed, 1 not built (an optional package is missing)" in out
    report = check_plugin(Registry(), "compressors", "needs-extra")
    assert report.ok and [(r.rule, r.skipped) for r in report.results] == [("load", False), ("construct", True)]


def test_check_without_arguments_checks_every_plugin(installed, capsys):
    rc, out, _ = run(capsys, "plugins", "check")
    assert rc == 1
    assert "PASS compressors:every" in out and "FAIL compressors:shuffled" in out
    assert "2 plugin(s) checked: 1 passed, 1 failed" in out


def test_check_verbose_lists_each_rule_and_json_has_every_report(installed, capsys):
    rc, out, _ = run(capsys, "plugins", "check", "compressors", "every", "--verbose")
    assert rc == 0 and "passed params.constructor" in out and "passed determinism.fresh" in out
    rc, out, _ = run(capsys, "plugins", "check", "compressors", "--json")
    assert rc == 1
    data = json.loads(out.strip().splitlines()[-1])
    assert data["ok"] is False
    assert [r["subject"] for r in data["reports"]] == ["compressors:every", "compressors:shuffled"]
    failed = {r["rule"] for r in data["reports"][1]["results"] if not r["passed"]}
    assert "indices.contract" in failed


def test_check_of_an_empty_group_passes_and_says_so(installed, capsys):
    rc, out, _ = run(capsys, "plugins", "check", "hand_detectors")
    assert rc == 0 and "no plugins registered in viewil.hand_detectors" in out


def test_check_of_an_unknown_group_or_name_is_a_one_line_usage_error(installed, capsys):
    rc, _, err = run(capsys, "plugins", "check", "compresors")
    assert rc == 2 and "did you mean 'compressors'" in err and "Traceback" not in err
    rc, _, err = run(capsys, "plugins", "check", "compressors", "evry")
    assert rc == 2 and "did you mean 'every'" in err and len(err.strip().splitlines()) == 1


def test_check_reports_a_plugin_that_does_not_load(monkeypatch, capsys):
    monkeypatch.setattr(md, "entry_points", lambda group: [EP("wrong", 42)] if group == "viewil.robots" else [])
    rc, out, _ = run(capsys, "plugins", "check", "robots")
    assert rc == 1 and "FAIL robots:wrong" in out and "failed load: robots plugin 'wrong' must be a class" in out


# plugins list -----------------------------------------------------------------------------------------------------
def test_list_json_includes_each_plugins_parameter_schema(installed, capsys):
    rc, out, _ = run(capsys, "plugins", "list", "--json")
    assert rc == 0
    report = json.loads(out.strip().splitlines()[-1])
    assert report["plugins"]["compressors"] == ["every", "shuffled"]
    field = report["params"]["compressors"]["every"]["properties"]["every_samples"]
    assert field == {
        "default": 2,
        "description": "keep every this many samples",
        "maximum": 100,
        "minimum": 1,
        "title": "Every Samples",
        "type": "integer",
    }
    assert report["params"]["robots"] == {}


def test_list_json_of_the_built_in_plugins_has_a_schema_for_each_loadable_one(capsys):
    rc, out, _ = run(capsys, "plugins", "list", "--json")
    report = json.loads(out.strip().splitlines()[-1])
    assert rc == 0
    for family, names in report["plugins"].items():
        assert sorted(report["params"][family]) == sorted(names)
        for name in names:
            assert report["params"][family][name]["type"] == "object"


def test_list_table_shows_groups_and_plugins(installed, capsys):
    rc, out, _ = run(capsys, "plugins", "list")
    assert rc == 0 and "viewil.compressors" in out and "every, shuffled" in out


# plugins new ------------------------------------------------------------------------------------------------------
@pytest.fixture
def clean_imports(monkeypatch, tmp_path):
    """Forget the packages generated under tmp_path after the test, so a later one cannot shadow them."""
    before = set(sys.modules)
    yield monkeypatch
    for name in set(sys.modules) - before:
        if str(getattr(sys.modules[name], "__file__", None) or "").startswith(str(tmp_path)):
            del sys.modules[name]


def load_generated(root: Path, monkeypatch) -> Registry:
    """A registry of the installed plugins plus the generated package's entry points, with it on sys.path."""
    monkeypatch.syspath_prepend(str(root))
    meta = tomllib.loads((root / "pyproject.toml").read_text())
    extra = [
        md.EntryPoint(name=name, value=value, group=group)
        for group, entries in meta["project"]["entry-points"].items()
        for name, value in entries.items()
    ]
    real = md.entry_points

    def eps(group):
        return [e for e in extra if e.group == group] + list(real(group=group))

    return Registry(entry_points=eps)


def run_generated_tests(path: Path) -> list[str]:
    """Import the generated test module and call each test in it; returns the names run."""
    spec = importlib.util.spec_from_file_location(f"generated_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    names = [n for n in dir(module) if n.startswith("test_")]
    for name in names:
        getattr(module, name)()
    return names


@pytest.mark.parametrize("family", list(GROUPS))
def test_new_writes_a_package_that_passes_its_checker(family, tmp_path, capsys, clean_imports):
    name = "demo-" + family.replace("_", "-")
    rc, out, _ = run(capsys, "plugins", "new", family, name, "--out", str(tmp_path))
    assert rc == 0, out
    root = tmp_path / name
    module = name.replace("-", "_")
    files = sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())
    assert files == sorted(
        ["README.md", "pyproject.toml", f"{module}/__init__.py", f"{module}/plugin.py", f"tests/test_{module}.py"]
    )
    assert f"wrote {root}" in out
    meta = tomllib.loads((root / "pyproject.toml").read_text())
    assert meta["project"]["entry-points"] == {f"viewil.{family}": {name: f"{module}.plugin:{meta_class(root)}"}}

    registry = load_generated(root, clean_imports)
    cls = registry.load(family, name)
    assert issubclass(cls, GROUPS[family])
    model = registry.params_model(family, name)
    assert model is not None and model.__name__ == f"{meta_class(root)}Params"
    bounded = [
        f
        for f, info in model.model_fields.items()
        if re.search(r"_(m|s|px|mps|samples|fraction)$", f) and any(type(m).__name__ in BOUNDS for m in info.metadata)
    ]
    assert bounded, f"{model.__name__} has no unit-named bounded field: {list(model.model_fields)}"
    report = check_plugin(registry, family, name)
    assert report.ok, report.summary()
    assert run_generated_tests(root / "tests" / f"test_{module}.py") == [
        "test_parameters_are_validated",
        f"test_passes_the_{family}_checker",
    ]


BOUNDS = {"Ge", "Gt", "Le", "Lt", "Interval"}


def meta_class(root: Path) -> str:
    source = next(root.glob("*/plugin.py")).read_text()
    found = re.findall(r"^class (\w+)\(\w+\):", source, flags=re.MULTILINE)
    return next(c for c in found if not c.endswith("Params"))


def test_new_refuses_to_overwrite(tmp_path, capsys):
    (tmp_path / "taken").mkdir()
    rc, _, err = run(capsys, "plugins", "new", "compressors", "taken", "--out", str(tmp_path))
    assert rc == 2 and "already exists; refusing to overwrite it" in err
    assert list((tmp_path / "taken").iterdir()) == []


@pytest.mark.parametrize(
    ("group", "name", "message"),
    [
        ("compressors", "Every_Third", "not a package-friendly slug"),
        ("compressors", "3rd", "not a package-friendly slug"),
        ("compressors", "every--third", "not a package-friendly slug"),
        ("compressors", "class", "a Python keyword"),
        ("compressors", "json", "a module 'json' is already importable here"),
        ("compresors", "every-third", "unknown plugin group 'compresors'; did you mean 'compressors'?"),
    ],
)
def test_new_refuses_bad_names_in_one_line(group, name, message, tmp_path, capsys):
    rc, _, err = run(capsys, "plugins", "new", group, name, "--out", str(tmp_path))
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_a_name_that_would_shadow_an_imported_class_still_gives_a_working_plugin(tmp_path, clean_imports):
    from view_core.testing.scaffold import new_plugin, plugin_names

    assert plugin_names("every-third") == ("every_third", "EveryThird")
    assert plugin_names("compressor") == ("compressor", "CompressorPlugin")
    root = new_plugin("viewil.compressors", "trajectory", tmp_path)  # the template imports Trajectory
    assert "class TrajectoryPlugin(Compressor):" in (root / "trajectory" / "plugin.py").read_text()
    report = check_plugin(load_generated(root, clean_imports), "compressors", "trajectory")
    assert report.ok, report.summary()


# the README -------------------------------------------------------------------------------------------------------
def readme_plugin_table() -> dict[str, set[str]]:
    """Group -> built-in names, from the table in the README's "Writing a plugin" section."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Writing a plugin", 1)[1].split("\n## ", 1)[0]
    table: dict[str, set[str]] = {}
    for line in section.splitlines():
        if line.startswith("| `viewil."):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            group = cells[0].strip("`").removeprefix("viewil.")
            table[group] = set(re.findall(r"`([^`]+)`", cells[-1]))
    return table


def test_the_readme_plugin_table_matches_the_registry():
    report = Registry().report()
    registered = {
        family: set(report["plugins"][family]) | set(report["broken"].get(family, {})) for family in report["plugins"]
    }
    built_in = {f: {i.name for i in Registry().info(f) if i.distribution == "viewil"} for f in GROUPS}
    assert all(built_in[f] <= registered[f] for f in GROUPS)
    assert readme_plugin_table() == built_in
