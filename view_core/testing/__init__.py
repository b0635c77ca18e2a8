"""Conformance checkers for viewil plugins: one per plugin group, the role Gymnasium's ``check_env`` plays.

Each checker takes a factory (the plugin class, or a callable taking the group's context arguments of
``view_core.interfaces.CONTEXT``) and returns a ``CheckReport`` of ``CheckResult(rule, passed, reason)`` rows::

    from view_core.testing import check_compressor
    check_compressor(EveryOther).raise_on_failure()   # PluginContractError listing every broken rule

``check_compressor``, ``check_sampler``, ``check_optimizer``, ``check_explorer``, ``check_robot``,
``check_hand_detector``, ``check_object_detector`` and ``check_residual`` are the checkers (each module's docstring
lists its rules); ``check_plugin(registry, group, name)`` runs the right one on a registered plugin through the
registry and ``check_installed`` on every one (``viewil plugins check``). Every group's checker also checks the
parameter model (``params.*``: ``Params`` is a ``view_core.params.Params`` whose defaults validate and match the
constructor). ``FakeWorld`` is the analytic point-cup world (a Robot and Demonstrator) the explorer checker drives,
``KeepEveryK`` a trivial compressor, and ``view_core.testing.scaffold`` writes a new plugin package that passes its
checker (``viewil plugins new``).

This package is part of the library: it imports no plugin and no heavy library, so third-party plugin packages can
run the checkers in their own tests.
"""

from view_core.testing.compressors import check_compressor
from view_core.testing.detectors import check_hand_detector, check_object_detector
from view_core.testing.explorers import check_explorer
from view_core.testing.fake_world import FakeWorld, FakeWorldParams
from view_core.testing.optimizers import check_optimizer
from view_core.testing.plugin import CHECKERS, check_installed, check_plugin
from view_core.testing.residuals import check_residual
from view_core.testing.results import CheckReport, CheckResult
from view_core.testing.robots import check_robot
from view_core.testing.samplers import check_sampler
from view_core.testing.synthetic import (
    DETECTOR_LABELS,
    ExplorationBench,
    KeepEveryK,
    detector_frames,
    detector_images,
    exploration_bench,
    keep_every_k,
    synthetic_trajectories,
)

__all__ = [
    "CheckReport",
    "CheckResult",
    "check_plugin",
    "check_installed",
    "CHECKERS",
    "check_compressor",
    "check_sampler",
    "check_optimizer",
    "check_explorer",
    "check_robot",
    "check_hand_detector",
    "check_object_detector",
    "check_residual",
    "FakeWorld",
    "FakeWorldParams",
    "KeepEveryK",
    "keep_every_k",
    "synthetic_trajectories",
    "detector_images",
    "detector_frames",
    "DETECTOR_LABELS",
    "ExplorationBench",
    "exploration_bench",
]
