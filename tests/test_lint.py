"""Lint and type-check as part of the tests, so the README's one test command covers them."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def tool(name: str) -> str:
    found = BIN / name
    return str(found) if found.exists() else (shutil.which(name) or name)


def run(*cmd: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)


def test_ruff_check():
    res = run(tool("ruff"), "check", "view_core", "plugins", "tests", "benchmarks")
    assert res.returncode == 0, res.stdout + res.stderr


def test_ruff_format():
    res = run(tool("ruff"), "format", "--check", "view_core", "plugins", "tests", "benchmarks")
    assert res.returncode == 0, res.stdout + res.stderr


def test_mypy_core_and_plugins():
    res = run(tool("mypy"))
    assert res.returncode == 0, res.stdout + res.stderr


def test_core_imports_no_plugin_or_heavy_library():
    # a fresh interpreter: importing every core module must not pull in a plugin or a heavy/hardware library
    code = (
        "import sys, pkgutil, importlib, view_core\n"
        "for m in pkgutil.walk_packages(view_core.__path__, 'view_core.'):\n"
        "    importlib.import_module(m.name)\n"
        "bad = sorted(n for n in sys.modules if n.split('.')[0] in "
        "{'pybullet', 'zenoh', 'cv2', 'torch', 'ur_rtde', 'pyrealsense2'} or n.startswith('viewil_'))\n"
        "print(','.join(bad))\n"
    )
    res = run(sys.executable, "-c", code)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "", f"core imported: {res.stdout.strip()}"
