"""``check_plugin``: run the group's checker on a registered plugin, created through the registry.

The plugin is loaded as the learn loop loads it (``Registry.load``: a plugin that fails to import or does not
implement its interface fails rule ``load``) and every instance is built by ``Registry.create``, so its parameters
are validated on the way exactly as in a trial.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from view_core.errors import PluginError
from view_core.interfaces import GROUPS
from view_core.registry import Registry, family_of
from view_core.testing.compressors import check_compressor
from view_core.testing.detectors import check_hand_detector, check_object_detector
from view_core.testing.explorers import check_explorer
from view_core.testing.optimizers import check_optimizer
from view_core.testing.residuals import check_residual
from view_core.testing.results import CheckReport, CheckResult
from view_core.testing.robots import check_robot
from view_core.testing.samplers import check_sampler

__all__ = ["CHECKERS", "check_plugin", "check_installed"]

#: plugin family -> its checker (each takes a factory and ``subject=``/``seed=`` keywords)
CHECKERS: dict[str, Callable[..., CheckReport]] = {
    "compressors": check_compressor,
    "samplers": check_sampler,
    "optimizers": check_optimizer,
    "explorers": check_explorer,
    "robots": check_robot,
    "hand_detectors": check_hand_detector,
    "object_detectors": check_object_detector,
    "residuals": check_residual,
}
assert set(CHECKERS) == set(GROUPS), "every plugin family needs a checker"


def check_plugin(registry: Registry, group: type | str, name: str, *, seed: int = 0) -> CheckReport:
    """Check plugin ``name`` of ``group`` ("compressors", "viewil.compressors" or the interface).

    Raises PluginNotFoundError (with the closest name) when nothing of that name is registered; a plugin that is
    registered but cannot be loaded gives a report whose rule ``load`` failed with the registry's error.
    """
    family = family_of(group)
    if name not in registry.names(family):  # names() refuses an unknown family, load() an unknown name
        registry.load(family, name)
    subject = f"{family}:{name}"
    try:
        registry.load(family, name)
    except PluginError as err:
        return CheckReport(
            subject=subject, group=family, results=[CheckResult(rule="load", passed=False, reason=str(err))]
        )

    def factory(*args: Any, **kwargs: Any) -> Any:
        return registry.create(family, name, *args, **kwargs)

    if family == "explorers":
        report = check_explorer(factory, registry=registry, subject=subject, seed=seed)
    else:
        report = CHECKERS[family](factory, subject=subject, seed=seed)
    report.results.insert(0, CheckResult(rule="load", passed=True))
    return report


def check_installed(registry: Registry, group: type | str | None = None, *, seed: int = 0) -> list[CheckReport]:
    """A report per registered plugin of ``group`` (every family when None), in family then name order."""
    families = list(GROUPS) if group is None else [family_of(group)]
    return [check_plugin(registry, family, name, seed=seed) for family in families for name in registry.names(family)]
