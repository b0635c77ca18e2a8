"""Every registered plugin, built-in or installed, passes its group's conformance checker (view_core.testing)."""

import pytest

from view_core.interfaces import GROUPS
from view_core.registry import Registry
from view_core.testing import check_plugin

REGISTERED = [(info.family, info.name) for family in GROUPS for info in Registry().info(family)]


@pytest.fixture(scope="module")
def registry():
    return Registry()


def test_the_built_in_plugins_are_registered():
    families = {family for family, _ in REGISTERED}
    assert {"compressors", "samplers", "optimizers", "explorers", "robots", "residuals"} <= families


@pytest.mark.parametrize(("family", "name"), REGISTERED, ids=[f"{f}:{n}" for f, n in REGISTERED])
def test_plugin_passes_its_checker(registry, family, name):
    report = check_plugin(registry, family, name)
    assert report.ok, report.summary()
