"""Every registered plugin, built-in or installed, passes its group's conformance checker (view_core.testing)."""

import importlib.util
from pathlib import Path

import pytest

from view_core.interfaces import GROUPS
from view_core.registry import Registry
from view_core.testing import check_plugin

#: plugins whose checker needs a running service: it runs against one in the named test file
NEEDS_SERVICE = {("robots", "ur10-zenoh"): "tests/plugins/test_robot_host.py (check_robot against a sim host)"}
REGISTERED = [
    (info.family, info.name)
    for family in GROUPS
    for info in Registry().info(family)
    if (info.family, info.name) not in NEEDS_SERVICE
]

#: built-in plugins that need what the test environment cannot have (an extra outside `all`, a model file that
#: cannot be downloaded offline): here their construction must be skipped, saying what to install; their own tests
#: run the checker on a fake backend. Each is checked in full once its package and its default model file are present.
NEEDS_ASSETS = {
    # tests/plugins/test_vision_mediapipe.py runs its checker on a fake mediapipe
    ("hand_detectors", "mediapipe"): lambda: (
        importlib.util.find_spec("mediapipe") is not None and Path("hand_landmarker.task").is_file()
    ),
}


@pytest.fixture(scope="module")
def registry():
    return Registry()


def test_the_built_in_plugins_are_registered():
    families = {family for family, _ in REGISTERED}
    assert {"compressors", "samplers", "optimizers", "explorers", "robots", "residuals"} <= families


@pytest.mark.parametrize(("family", "name"), REGISTERED, ids=[f"{f}:{n}" for f, n in REGISTERED])
def test_plugin_passes_its_checker(registry, family, name):
    report = check_plugin(registry, family, name)
    if NEEDS_ASSETS.get((family, name), lambda: True)():
        assert report.ok, report.summary()
        return
    construct = [r for r in report.results if r.rule == "construct"]
    assert [r.rule for r in report.results] == ["load", "construct"], report.summary()
    if importlib.util.find_spec("mediapipe") is None:
        # without its package the plugin loads, and building it is skipped with what to install; nothing else runs
        assert report.ok, report.summary()
        assert construct[0].skipped and "pip install 'viewil[mediapipe]'" in construct[0].reason
    else:
        # with the package but no model file (none can be downloaded here), building fails naming the file and
        # where to get one: a user's setting to fix
        assert not construct[0].passed and not construct[0].skipped, report.summary()
        assert "hand_landmarker.task" in construct[0].reason and "no such file" in construct[0].reason
