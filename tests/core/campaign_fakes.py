"""A cheap, deterministic stand-in for ``view_core.learn.run_trial`` (and a robot factory) for the campaign tests.

Lives beside the tests, never in the library. Ray workers import it by module name: the tests put this folder on
``PYTHONPATH`` before Ray starts, and every Ray process (raylet, workers, extra nodes of a local cluster) inherits the
test process's environment; driver subprocesses get it through ``env=``.

Behaviour is chosen per variant through ``explorer_params`` (so one campaign mixes healthy and broken arms):
``behaviour`` = "ok" (default), "raise" (every attempt raises), "hang" (sleeps for an hour), "flaky" (raises on the
first attempt, succeeds later: a marker file in ``marker_dir`` remembers across processes), "die-once" (the first
attempt kills its process); ``work_s``: seconds of busy CPU work per trial, ``sleep_s``: seconds of idle waiting.
A config with ``residual_path`` reads that file (as a worker on another node would have to) and, when it holds a
``FakeResidual``, needs half the rollouts.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from fake_world import FakeWorld
from pydantic import Field

from view_core.campaign.rows import TrialRow
from view_core.config import LearnConfig
from view_core.interfaces import Residual
from view_core.learn import RolloutRecord, TrialResult
from view_core.params import Params

FAKE_TRIAL = "campaign_fakes:fake_trial"
FAKE_ROBOT = "campaign_fakes:fake_robot"


class FakeRobot:
    """Counts how often it is used; ``close`` is safe twice."""

    created = 0

    def __init__(self) -> None:
        FakeRobot.created += 1
        self.serial = FakeRobot.created
        self.pid = os.getpid()
        self.trials = 0
        self.closed = False

    def close(self) -> None:
        self.closed = True


def fake_robot(config: LearnConfig, registry: Any) -> FakeRobot:
    return FakeRobot()


class CountingWorld(FakeWorld):
    """The analytic fake world, counting the demonstrations recorded on it."""

    def __init__(self) -> None:
        super().__init__()
        self.demos = 0

    def demonstrate(self, task: Any, scene: Any, rng: np.random.Generator) -> Any:
        self.demos += 1
        return super().demonstrate(task, scene, rng)


def counting_world(config: LearnConfig, registry: Any) -> CountingWorld:
    """A robot factory for the real trial function: a CountingWorld whatever the config names."""
    return CountingWorld()


def _marker(params: dict[str, Any], seed: int, tag: str) -> Path:
    return Path(params["marker_dir"]) / f"{tag}-{seed}"


def _busy(seconds: float) -> None:
    end = time.perf_counter() + seconds
    x = 0.0
    while time.perf_counter() < end:
        x += 1.0


def fake_trial(
    config: LearnConfig, seed: int, *, registry: Any = None, robot: FakeRobot | None = None, demos: Any = None
) -> TrialResult:
    """Rollouts and success drawn from ``seed`` and the noise level; bit-identical for the same (config, seed).

    ``demos``: the worker's DemoCache, which it passes with the robot (nothing is demonstrated here).
    """
    params = config.explorer_params
    behaviour = params.get("behaviour", "ok")
    if behaviour == "raise":
        raise RuntimeError(f"fake trial {seed} always fails")
    if behaviour == "hang":
        time.sleep(3600)
    if behaviour == "flaky":
        marker = _marker(params, seed, "flaky")
        if not marker.exists():
            marker.touch()
            raise RuntimeError(f"fake trial {seed} fails on its first attempt")
    if behaviour == "die-once":
        marker = _marker(params, seed, "die")
        if not marker.exists():
            marker.touch()
            os._exit(3)
    t0 = time.perf_counter()
    _busy(float(params.get("work_s", 0.0)))
    time.sleep(float(params.get("sleep_s", 0.0)))
    if robot is not None:
        robot.trials += 1
    rng = np.random.default_rng([seed, int(config.noise_std_m * 1000)])
    rollouts = int(min(config.budget, 1 + rng.poisson(4 + 60 * config.noise_std_m)))
    if config.residual_path is not None:
        FakeResidual.load(config.residual_path)
        rollouts = max(1, rollouts // 2)
    success = bool(rng.random() < 0.95 - config.noise_std_m) and rollouts < config.budget
    grasp = int(rng.integers(0, rollouts + 1))
    true = rng.uniform(0.3, 0.7, size=(4, 3))
    prior = true + rng.normal(0.0, config.noise_std_m, size=true.shape)
    prior[0] = true[0]
    rewards = np.sort(rng.uniform(-200, -5, size=rollouts))
    log = [
        RolloutRecord(
            index=i,
            subtask=0,
            phase="grasp" if i < grasp else "task",
            rewards=[float(rewards[i]), float(rewards[i] / 2)],
            score=float(rewards[i] / 2),
            positions_m=prior.tolist(),
            holding_grasp=i >= grasp,
            physics_success=success and i == rollouts - 1,
            object_lost=False,
            sim_steps=500,
            wall_s=0.001,
        )
        for i in range(rollouts)
    ]
    where = f"robot {robot.pid}-{robot.serial}" if robot is not None else "no robot"
    if config.residual_path is not None:
        where += f"; residual {config.residual_path}"
    return TrialResult(
        task=config.task,
        seed=seed,
        success=success,
        rollouts=rollouts,
        grasp_rollouts=grasp,
        task_rollouts=rollouts - grasp,
        waypoints=4,
        wall_s=time.perf_counter() - t0,
        explorer_done=success,
        physics_success=success,
        physics_reason=where,
        object_lost_rollouts=0,
        prior_waypoints_m=prior.tolist(),
        solution_waypoints_m=true.tolist() if success else None,
        true_waypoints_m=true.tolist(),
        log=log,
    )


class FakeResidualParams(Params):
    scale: float = Field(1.0, gt=0.0, description="multiplies the learned offset")


class FakeResidual(Residual):
    """A residual that learns the mean offset (solved - prior) and saves it as JSON; records what it was fitted on."""

    Params: ClassVar[type[FakeResidualParams]] = FakeResidualParams

    def __init__(self, *, seed: int, scale: float = 1.0) -> None:
        self.seed = seed
        self.scale = scale
        self.offset = np.zeros(3)

    def fit(self, priors_m: np.ndarray, solved_m: np.ndarray) -> dict[str, Any]:
        assert priors_m.shape == solved_m.shape and priors_m.shape[1] == 3
        self.offset = self.scale * np.mean(solved_m - priors_m, axis=0)
        return {"pairs": int(priors_m.shape[0]), "offset": self.offset}

    def predict(self, waypoints_m: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.offset, np.shape(waypoints_m)).copy()

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps({"fake_residual": self.offset.tolist(), "seed": self.seed}))

    @classmethod
    def load(cls, path: str | Path) -> FakeResidual:
        data = json.loads(Path(path).read_text())
        out = cls(seed=int(data["seed"]))
        out.offset = np.asarray(data["fake_residual"])
        return out


def fake_registry() -> Any:
    """A Registry whose only residual is FakeResidual, registered as 'fake' (the residual stage's fit)."""
    import importlib.metadata as md

    from view_core.registry import Registry

    eps = [md.EntryPoint(name="fake", value="campaign_fakes:FakeResidual", group="viewil.residuals")]
    return Registry(entry_points=lambda group: [e for e in eps if e.group == group])


def not_a_trial(config: LearnConfig, seed: int, **kwargs: Any) -> int:
    """A trial function that returns the wrong thing."""
    return 42


def partial_trial(config: LearnConfig, seed: int, **kwargs: Any) -> dict[str, Any]:
    """A trial function that returns a dict lacking most of TrialResult's fields."""
    return {"success": True, "rollouts": 3}


def dict_trial(config: LearnConfig, seed: int, **kwargs: Any) -> dict[str, Any]:
    """``fake_trial``'s result as a dict (``TrialResult.to_dict()``), as a trial function may return it."""
    return fake_trial(config, seed).to_dict()


def trial_row(**fields: Any) -> TrialRow:
    """A ``trials`` row of a done trial, with ``fields`` replacing the defaults (for tests of readers)."""
    base: dict[str, Any] = {
        "id": 1,
        "campaign_id": 1,
        "run_id": 1,
        "key": "main/v/task=pick/0000",
        "stage": "main",
        "variant": "v",
        "label": "v",
        "task": "pick",
        "noise_model": "gaussian",
        "noise_std_m": 0.15,
        "compressor": "squishe",
        "explorer": "view",
        "residual": None,
        "cell_json": '{"task": "pick"}',
        "trial_index": 0,
        "seed": 0,
        "config_hash": "0" * 16,
        "config_json": "{}",
        "status": "done",
        "success": 1,
        "rollouts": 1,
        "grasp_rollouts": 1,
        "task_rollouts": 0,
        "waypoints": 4,
        "explorer_done": 1,
        "physics_success": 1,
        "physics_reason": "",
        "object_lost_rollouts": 0,
        "wall_s": 1.0,
        "attempts": 1,
        "node": "n",
        "worker_pid": 1,
        "error": None,
        "waypoints_json": None,
        "finished_at": 0.0,
    }
    return TrialRow(**{**base, **fields})
