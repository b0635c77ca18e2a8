"""Fake plugins with parameter models, for checks of campaign specs, and two ways to register them.

``fake_registry_all()`` injects their entry points into a ``Registry`` (unit tests); ``write_distribution(folder)``
writes a fake installed distribution (a ``.dist-info`` with ``entry_points.txt``) into ``folder``, so a ``Registry()``
in a process with ``folder`` on ``sys.path`` / ``PYTHONPATH`` (the CLI, a driver subprocess) finds them exactly as
it finds a third party's plugins. Importable by module name (this folder is on the path in the tests).

The fake explorer's parameters are also where ``campaign_fakes.fake_trial`` reads its behaviour from (``behaviour``,
``marker_dir``, ``work_s``, ``sleep_s``), so a spec that runs the fake trial passes the full plugin check.
"""

from __future__ import annotations

import importlib.metadata as md
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from view_core.interfaces import Explorer, Sampler, Seed
from view_core.model import Feedback, Phase, Plan
from view_core.params import Params, plugin_field, plugin_params_field
from view_core.registry import Registry

__all__ = ["FakeExplorer", "FakeSampler", "ENTRY_POINTS", "fake_registry_all", "write_distribution"]


class FakeSamplerParams(Params):
    temperature: float = Field(1.0, gt=0.0, description="softmax temperature over the unvisited regions")


class FakeSampler(Sampler):
    """Picks the unvisited region farthest from the visited ones."""

    Params: ClassVar[type[FakeSamplerParams]] = FakeSamplerParams

    def __init__(self, *, seed: Seed, temperature: float = 1.0) -> None:
        self.temperature = FakeSamplerParams(temperature=temperature).temperature

    def select(self, unvisited: np.ndarray, visited: np.ndarray) -> int:
        d = np.linalg.norm(unvisited[:, None, :] - visited[None, :, :], axis=2).min(axis=1)
        return int(np.argmax(d))


class FakeExplorerParams(Params):
    sampler: str = plugin_field("samplers", "fake", "the sampler plugin")
    sampler_params: dict[str, Any] | None = plugin_params_field("sampler", "its parameters")
    patience: int = Field(3, ge=1, description="rollouts before it gives up")
    behaviour: Literal["ok", "raise", "hang", "flaky", "die-once"] = "ok"
    marker_dir: str = "/nonexistent"
    work_s: float = Field(0.0, ge=0.0)
    sleep_s: float = Field(0.0, ge=0.0)


class FakeExplorer(Explorer):
    """Replays the prior; declares the subtask solved after ``patience`` rollouts."""

    Params: ClassVar[type[FakeExplorerParams]] = FakeExplorerParams

    def __init__(self, problem: Any, *, registry: Registry, seed: Seed, **params: Any) -> None:
        super().__init__(problem, registry=registry, seed=seed)
        self.params = FakeExplorerParams(**params)
        self.sampler = registry.create("samplers", self.params.sampler, seed=seed, **(self.params.sampler_params or {}))
        self.told = 0

    def _plan(self) -> Plan:
        h = self.problem.subtask.prior.hand
        return Plan(positions_m=h.positions_m, gripper=h.gripper, index=np.arange(len(h)))

    def _ask(self) -> Plan:
        return self._plan()

    def _tell(self, feedback: Feedback) -> None:
        self.told += 1

    @property
    def done(self) -> bool:
        return self.told >= self.params.patience

    @property
    def phase(self) -> Phase:
        return "task"

    @property
    def solution(self) -> Plan | None:
        return self._plan() if self.done else None


#: (group, name, "module:attribute") of every fake plugin
ENTRY_POINTS = (
    ("viewil.robots", "fake-world", "view_core.testing.fake_world:FakeWorld"),
    ("viewil.compressors", "keep-every-k", "view_core.testing.synthetic:KeepEveryK"),
    ("viewil.explorers", "fake", "plugin_fakes:FakeExplorer"),
    ("viewil.samplers", "fake", "plugin_fakes:FakeSampler"),
    ("viewil.residuals", "fake", "campaign_fakes:FakeResidual"),
    ("viewil.robots", "needs-a-missing-module", "no_such_module_xyz.arm:Arm"),
)


#: a spec's [base] lines naming the fake robot, compressor and explorer
FAKE_PLUGINS_TOML = """robot = "fake-world"
compressor = "keep-every-k"
explorer = "fake"
"""


def fake_registry_all() -> Registry:
    """A Registry holding only the fake plugins."""
    eps = [md.EntryPoint(name=n, value=v, group=g) for g, n, v in ENTRY_POINTS]
    return Registry(entry_points=lambda group: [e for e in eps if e.group == group])


def write_distribution(folder: Path) -> Path:
    """Write the fake distribution ``viewil-test-fakes`` into ``folder`` (put ``folder`` on the path to install it)."""
    info = folder / "viewil_test_fakes-0.0.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: viewil-test-fakes\nVersion: 0.0\n")
    groups: dict[str, list[str]] = {}
    for group, name, value in ENTRY_POINTS:
        groups.setdefault(group, []).append(f"{name} = {value}")
    (info / "entry_points.txt").write_text("".join(f"[{g}]\n" + "\n".join(v) + "\n\n" for g, v in groups.items()))
    return folder


class EP:
    """An entry point that loads ``obj`` as it is, for registries built in tests (``registry_with``)."""

    def __init__(self, name, obj):
        self.name, self.value, self.obj = name, f"tests:{name}", obj
        self.dist = type("D", (), {"name": "tests"})()

    def load(self):
        return self.obj


def registry_with(family: str, **plugins: Any) -> Registry:
    """The installed plugins plus ``plugins`` (name -> class, "_" read as "-") in ``viewil.<family>``."""

    def eps(group):
        found = list(md.entry_points(group=group))
        if group == f"viewil.{family}":
            found += [EP(k.replace("_", "-"), v) for k, v in plugins.items()]
        return found

    return Registry(entry_points=eps)
