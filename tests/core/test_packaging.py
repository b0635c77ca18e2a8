"""The core installs without the heavy libraries: every view_core module imports without torch, pybullet, Ray,
bayesian-optimization and scikit-learn, and the plugins that need them are reported broken with the extra to install.

Nothing is uninstalled: a fresh interpreter gets an import blocker for those libraries, as if they were absent.
"""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BLOCKED = ("torch", "pybullet", "pybullet_data", "pybullet_utils", "ray", "bayes_opt", "sklearn")

#: installs a finder that refuses the blocked top-level packages, as a missing distribution would
BLOCKER = f"""
import importlib.abc, sys
BLOCKED = {BLOCKED!r}
class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}} (blocked by the test)", name=name)
        return None
sys.meta_path.insert(0, Blocker())
"""


def run_blocked(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", BLOCKER + code], cwd=ROOT, capture_output=True, text=True, check=False, timeout=300
    )


def test_the_blocker_blocks():
    res = run_blocked("import torch\n")
    assert res.returncode != 0 and "blocked by the test" in res.stderr


def test_every_core_module_imports_without_the_heavy_libraries():
    code = (
        "import importlib, json, pkgutil, view_core\n"
        "names = [m.name for m in pkgutil.walk_packages(view_core.__path__, 'view_core.')]\n"
        "failed = {}\n"
        "for name in names:\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except Exception as exc:\n"
        "        failed[name] = f'{type(exc).__name__}: {exc}'\n"
        "heavy = sorted(n for n in sys.modules if n.split('.')[0] in BLOCKED)\n"
        "print(json.dumps({'names': names, 'failed': failed, 'heavy': heavy}))\n"
    )
    res = run_blocked(code)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["failed"] == {}
    assert out["heavy"] == []
    # the campaign engine, its Ray backend module (Ray imported lazily) and the reports are among them
    assert {"view_core.campaign.runner", "view_core.campaign.driver", "view_core.report.figures"} <= set(out["names"])


def test_plugins_that_need_a_missing_library_are_listed_broken_with_the_extra_to_install():
    code = "import json\nfrom view_core.registry import Registry\nprint(json.dumps(Registry().report()))\n"
    res = run_blocked(code)
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    broken, loadable = report["broken"], report["plugins"]
    # the simulated world imports pybullet when it connects, not when it loads: then it loads; else it is broken
    assert ("pybullet-panda" in loadable["robots"]) != ("pybullet-panda" in broken.get("robots", {}))
    if "pybullet-panda" in broken.get("robots", {}):
        assert "install it with: pip install 'viewil[sim]'" in broken["robots"]["pybullet-panda"]
    assert "install it with: pip install 'viewil[residual]'" in broken["residuals"]["mlp"]
    assert "install it with: pip install 'viewil[explore]'" in broken["optimizers"]["bo"]
    for family, names in broken.items():
        for name, error in names.items():
            assert "failed to import: ModuleNotFoundError" in error, (family, name, error)
            assert "install it with: pip install 'viewil[" in error, (family, name, error)
    # the plugins that need only the core still load
    assert {"squishe", "uniform"} <= set(loadable["compressors"])


def test_the_core_dependencies_are_what_the_core_needs_and_the_extras_bring_the_rest():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    names = {d.split(">")[0].split("<")[0].split("[")[0].split("=")[0].strip() for d in project["dependencies"]}
    assert names == {"numpy", "pydantic", "rich", "matplotlib"}
    extras = project["optional-dependencies"]
    assert {"sim", "explore", "residual", "ray", "host", "ur", "realsense", "all", "dev"} <= set(extras)
    assert any(d.startswith("pybullet") for d in extras["sim"]) and any(
        d.startswith("torch") for d in extras["residual"]
    )
    assert any(d.startswith("ray[default]") for d in extras["ray"])
    assert {"viewil[sim,explore,residual,ray,host,vision]"} <= set(extras["all"])
    setup = (ROOT / "scripts" / "setup.sh").read_text()
    assert setup.index("torch==2.13.0") < setup.index("-e '.[all,dev,realsense]'")
