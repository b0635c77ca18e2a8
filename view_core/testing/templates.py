"""The sources ``viewil plugins new`` writes, one working plugin per group (``string.Template``, ``$Class`` etc.).

Each plugin declares a ``Params`` model with at least one bounded, unit-named field, really does its job in the
simplest honest way, and passes its group's checker as generated (``tests/core/test_plugins_cli.py`` checks that).
Placeholders: ``$Class`` (the plugin class), ``$module`` (its package), ``$name`` (the entry-point name),
``$group`` (the family, "compressors"), ``$dist`` (the distribution name), ``$checker`` (the checker's name).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PluginTemplate", "TEMPLATES", "PYPROJECT", "README", "INIT", "TEST"]


@dataclass(frozen=True, kw_only=True)
class PluginTemplate:
    """One group's plugin: what it does (one line), its module source, and a parameter value its model refuses."""

    summary: str
    source: str
    bad_param: str


PYPROJECT = """\
[build-system]
requires = ["setuptools>=69"]
build-backend = "setuptools.build_meta"

[project]
name = "$dist"
version = "0.1.0"
description = "$summary"
requires-python = ">=3.11"
dependencies = ["viewil>=0.1", "numpy>=1.26", "pydantic>=2.6"]

[project.optional-dependencies]
dev = ["pytest>=8"]

[project.entry-points."viewil.$group"]
$name = "$module.plugin:$Class"

[tool.setuptools]
packages = ["$module"]

[tool.pytest.ini_options]
pythonpath = ["."]
testpaths = ["tests"]
filterwarnings = ["error"]
"""

README = """\
# $dist

$summary: a viewil plugin registered as `$name` in the entry-point group `viewil.$group`.

```bash
pip install -e '.[dev]'
viewil plugins list                  # shows $name under viewil.$group
viewil plugins check $group $name    # the conformance checker viewil runs on every plugin
pytest                               # the same checker, and the plugin's own tests
```

The plugin's parameters are the fields of `${Class}Params` in `$module/plugin.py`; `viewil plugins list --json`
shows them as a JSON schema.
"""

INIT = '''\
"""$summary (viewil plugin ``$name`` of ``viewil.$group``)."""

from $module.plugin import $Class, ${Class}Params

__all__ = ["$Class", "${Class}Params"]
'''

TEST = '''\
"""$Class against viewil's contract for $group (``view_core.testing.$checker``)."""

import pytest
from pydantic import ValidationError
from view_core.testing import $checker

from $module import $Class, ${Class}Params


def test_passes_the_${group}_checker():
    $checker($Class).raise_on_failure()


def test_parameters_are_validated():
    ${Class}Params()  # the defaults are valid
    with pytest.raises(ValidationError):
        ${Class}Params($bad_param)
'''

COMPRESSOR = '''\
"""$Class: a viewil compressor that keeps every k-th sample of a trajectory and its last one."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydantic import Field
from view_core.interfaces import Compressor
from view_core.model import Trajectory
from view_core.params import Params

__all__ = ["$Class", "${Class}Params"]


class ${Class}Params(Params):
    """``$Class``'s parameters."""

    stride_samples: int = Field(3, ge=1, le=100_000, description="keep every this many samples (and the last one)")


class $Class(Compressor):
    """Keep sample 0, every ``stride_samples``-th sample after it, and the last sample."""

    Params: ClassVar[type[${Class}Params]] = ${Class}Params
    params: ${Class}Params  # validated from the keyword arguments by the base class's __init__

    def compress(self, trajectory: Trajectory) -> np.ndarray:
        """(K,) int64 kept sample indices of ``trajectory``: strictly increasing, the first and last included."""
        n = len(trajectory)
        kept = np.arange(0, n, self.params.stride_samples, dtype=np.int64)
        if n > 0 and kept[-1] != n - 1:
            kept = np.append(kept, np.int64(n - 1))
        return kept
'''

SAMPLER = '''\
"""$Class: a viewil sampler that picks the unvisited region farthest from everything visited."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import Field
from view_core.arrays import as_array
from view_core.checks import Seed, seed_sequence
from view_core.errors import ShapeError
from view_core.interfaces import Sampler
from view_core.params import Params, parse_params

__all__ = ["$Class", "${Class}Params"]


class ${Class}Params(Params):
    """``$Class``'s parameters."""

    tie_tol_m: float = Field(
        1e-9, ge=0.0, le=1.0, description="distances this close (metres) count as a tie, broken at random"
    )


class $Class(Sampler):
    """Farthest-point sampling: the unvisited centroid whose nearest visited point is farthest away.

    Ties (within ``tie_tol_m``) are broken with the sampler's own generator, seeded on construction.
    """

    Params: ClassVar[type[${Class}Params]] = ${Class}Params

    def __init__(self, *, seed: Seed, **params: Any) -> None:
        self.params: ${Class}Params = parse_params("$Class", ${Class}Params, params)
        self._rng = np.random.default_rng(seed_sequence(seed, owner="$Class"))

    def select(self, unvisited: np.ndarray, visited: np.ndarray) -> int:
        """unvisited: (U, d), visited: (V, d), V >= 1 -> the row of ``unvisited`` to try next."""
        u = as_array("unvisited", unvisited, (None, None))
        v = as_array("visited", visited, (None, u.shape[1]))
        if u.shape[0] == 0 or v.shape[0] == 0:
            got = f"U={u.shape[0]}, V={v.shape[0]}"
            raise ShapeError(f"$Class.select: expected U >= 1 and V >= 1 rows, got {got}")
        nearest = np.linalg.norm(u[:, None, :] - v[None, :, :], axis=2).min(axis=1)
        best = np.flatnonzero(nearest >= nearest.max() - self.params.tie_tol_m)
        return int(best[0] if best.size == 1 else self._rng.choice(best))
'''

OPTIMIZER = '''\
"""$Class: a viewil optimizer doing random search, uniform over the box or near the best point so far."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import Field
from view_core.checks import Seed
from view_core.interfaces import Optimizer
from view_core.model import Box
from view_core.params import Params, parse_params

__all__ = ["$Class", "${Class}Params"]


class ${Class}Params(Params):
    """``$Class``'s parameters."""

    explore_prob: float = Field(
        0.5, ge=0.0, le=1.0, description="chance that an ask is uniform over the box rather than near the best point"
    )
    local_std_fraction: float = Field(
        0.1, gt=0.0, le=1.0, description="std of an ask near the best point, as a fraction of each axis' width"
    )


class $Class(Optimizer):
    """Random search: each ask is uniform over the box with probability ``explore_prob``, else Gaussian around the
    best point told so far. The core's ``Optimizer`` asks ``x0`` first, clips into the box and enforces ask/tell.
    """

    Params: ClassVar[type[${Class}Params]] = ${Class}Params

    def __init__(self, bounds: Box, *, seed: Seed, x0: np.ndarray | None = None, **params: Any) -> None:
        super().__init__(bounds, seed=seed, x0=x0)
        self.params: ${Class}Params = parse_params("$Class", ${Class}Params, params)
        self._rng = np.random.default_rng(self.seed_sequence)

    def _ask(self) -> np.ndarray:
        lo, hi = self.bounds.lower, self.bounds.upper
        best = self.best
        if best is None or self._rng.random() < self.params.explore_prob:
            x: np.ndarray = self._rng.uniform(lo, hi)
        else:
            x = best[0] + self._rng.normal(0.0, 1.0, lo.shape) * self.params.local_std_fraction * (hi - lo)
        return x

    def _tell(self, x: np.ndarray, value: float) -> None:
        """Nothing to learn beyond the best point, which the core keeps (``self.best``)."""
'''

EXPLORER = '''\
"""$Class: a viewil explorer that replays the prior, retrying with a jittered grasp until the object is held."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import Field
from view_core.checks import Seed
from view_core.interfaces import ExplorationProblem, Explorer
from view_core.model import Feedback, Phase, Plan
from view_core.params import Params, parse_params
from view_core.registry import Registry

__all__ = ["$Class", "${Class}Params"]


class ${Class}Params(Params):
    """``$Class``'s parameters."""

    jitter_m: float = Field(
        0.01, ge=0.0, le=0.1, description="std of the random offset of the grasp waypoint on each retry, metres"
    )
    max_rollouts: int = Field(10, ge=1, le=10_000, description="rollouts before taking the best plan so far")


class $Class(Explorer):
    """Replay the subtask's prior; while the object is not held on the row after the grasp, retry with the grasp
    waypoint moved by Gaussian noise of ``jitter_m`` per axis around the prior's.

    Done when a rollout holds the object there (its plan is the solution), or after ``max_rollouts`` (the plan
    with the highest summed reward is). Every plan covers all of the subtask's rows; ``phase`` is "grasp".
    """

    Params: ClassVar[type[${Class}Params]] = ${Class}Params

    def __init__(self, problem: ExplorationProblem, *, registry: Registry, seed: Seed, **params: Any) -> None:
        super().__init__(problem, registry=registry, seed=seed)
        self.params: ${Class}Params = parse_params("$Class", ${Class}Params, params)
        self._rng = np.random.default_rng(self.seed_sequence)
        hand = problem.subtask.prior.hand
        self._prior = problem.workspace.clip(np.asarray(hand.positions_m, dtype=np.float64))
        self._gripper = np.asarray(hand.gripper, dtype=np.float64)
        self._rollouts = 0
        self._best: tuple[float, Plan] | None = None
        self._solution: Plan | None = None

    def _ask(self) -> Plan:
        positions = self._prior.copy()
        if self._rollouts > 0:
            g = self.problem.subtask.grasp_index
            positions[g] += self._rng.normal(0.0, self.params.jitter_m, 3)
        return Plan(
            positions_m=self.problem.workspace.clip(positions),
            gripper=self._gripper,
            index=np.arange(positions.shape[0]),
        )

    def _tell(self, feedback: Feedback) -> None:
        self._rollouts += 1
        score = float(np.sum(feedback.rewards))
        if self._best is None or score > self._best[0]:
            self._best = (score, feedback.plan)
        if feedback.held_at(self.problem.subtask.grasp_index + 1):
            self._solution = feedback.plan
        elif self._rollouts >= self.params.max_rollouts:
            self._solution = self._best[1]

    @property
    def done(self) -> bool:
        return self._solution is not None

    @property
    def phase(self) -> Phase:
        return "grasp"

    @property
    def solution(self) -> Plan | None:
        return self._solution
'''

ROBOT = '''\
"""$Class: a viewil robot wrapping a tiny analytic world (a point hand and a point object on a table)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import Field
from view_core.errors import RobotNotConnectedError
from view_core.interfaces import Robot
from view_core.model import Box, Camera, Plan, RolloutResult, Scene
from view_core.params import Params, parse_params

__all__ = ["$Class", "${Class}Params"]

#: where waypoints may go, metres (base frame; the table top is z = 0)
WORKSPACE = Box(lower=np.array([0.2, -0.4, 0.0]), upper=np.array([0.8, 0.4, 0.5]))
HOME_M = (0.3, 0.0, 0.4)


class ${Class}Params(Params):
    """``$Class``'s parameters."""

    grasp_radius_m: float = Field(
        0.02, gt=0.0, le=0.2, description="a closing gripper holds the object within this distance of it, metres"
    )
    speed_mps: float = Field(0.5, gt=0.0, le=5.0, description="hand speed between waypoints, m/s (sets duration_s)")


class $Class(Robot):
    """A point hand over a point object, computed analytically: no physics, no camera. Replace the body of
    ``execute`` (and ``connect``/``close``) with your arm's driver.

    A waypoint where the gripper closes holds the object when the hand is within ``grasp_radius_m`` of it; a held
    object follows the hand and drops to the table where the gripper opens. Waypoints are clipped into the workspace.
    """

    Params: ClassVar[type[${Class}Params]] = ${Class}Params

    def __init__(self, **params: Any) -> None:
        self.params: ${Class}Params = parse_params("$Class", ${Class}Params, params)
        self._connected = False
        self._object_m = np.array([0.5, 0.0, 0.0])

    def _live(self, what: str) -> None:
        if not self._connected:
            raise RobotNotConnectedError(f"$Class.{what}: not connected; call connect() first")

    def connect(self) -> None:
        self._connected = True

    def close(self) -> None:
        self._connected = False

    def reset(self, *, seed: int | None = None, scene: Scene | None = None) -> None:
        """Hand home; the object where ``scene`` says (without one, where the last reset put it)."""
        self._live("reset")
        if scene is not None:
            self._object_m = np.array(scene.object_position_m, dtype=np.float64)

    def home(self) -> None:
        self._live("home")

    def execute(self, plan: Plan, *, render: bool = False) -> RolloutResult:
        """Visit the plan's waypoints from home; no frames are rendered."""
        self._live("execute")
        if not isinstance(plan, Plan):
            raise TypeError(f"$Class.execute: expected a view_core Plan, got {type(plan).__name__}")
        hand = np.array(HOME_M)
        obj = self._object_m.copy()
        held, prev, duration_s = False, 0.0, 0.0
        ee, objs, holding = [], [], []
        for p, g in zip(WORKSPACE.clip(plan.positions_m), plan.gripper, strict=True):
            duration_s += float(np.linalg.norm(p - hand)) / self.params.speed_mps
            hand = p
            if g >= 0.5 > prev and float(np.linalg.norm(hand - obj)) <= self.params.grasp_radius_m:
                held = True
            if g < 0.5 <= prev and held:
                held = False
                obj = np.array([hand[0], hand[1], WORKSPACE.lower[2]])
            if held:
                obj = hand.copy()
            prev = float(g)
            ee.append(hand.copy())
            objs.append(obj.copy())
            holding.append(held)
        return RolloutResult(
            ee_positions_m=np.array(ee),
            object_positions_m=np.array(objs),
            holding=np.array(holding),
            object_start_m=self._object_m,
            object_final_m=obj,
            object_upright=True,
            duration_s=duration_s,
        )

    @property
    def camera(self) -> Camera | None:
        return None

    @property
    def home_position_m(self) -> np.ndarray:
        return np.array(HOME_M)

    @property
    def workspace(self) -> Box:
        return WORKSPACE
'''

HAND_DETECTOR = '''\
"""$Class: a viewil hand detector that finds skin-coloured pixels by a colour threshold."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydantic import Field
from view_core.errors import ShapeError
from view_core.interfaces import HandDetection, HandDetector
from view_core.params import Params

__all__ = ["$Class", "${Class}Params"]


class ${Class}Params(Params):
    """``$Class``'s parameters."""

    min_area_px: int = Field(20, ge=1, le=100_000_000, description="fewest skin pixels that count as a hand")
    min_red: int = Field(95, ge=0, le=255, description="least red value of a skin pixel (Kovac's rule: 95)")


class $Class(HandDetector):
    """The box around the skin-coloured pixels (Kovac et al.'s RGB rule), the wrist at the box's bottom middle.

    ``score`` is the fraction of the box the skin covers. ``contact`` is always False: this detector sees only
    the hand; judge contact from an object detector's boxes.
    """

    Params: ClassVar[type[${Class}Params]] = ${Class}Params
    params: ${Class}Params  # validated from the keyword arguments by the base class's __init__

    def detect(self, rgb: np.ndarray) -> HandDetection | None:
        """rgb: (H, W, 3) uint8 -> the hand, or None."""
        img = np.asarray(rgb)
        if img.ndim != 3 or img.shape[2] != 3:
            raise ShapeError(f"$Class.detect: expected an (H, W, 3) image, got shape {img.shape}")
        c = img.astype(np.int16)
        r, g, b = c[..., 0], c[..., 1], c[..., 2]
        skin = (r > self.params.min_red) & (g > 40) & (b > 20) & (r > g) & (r > b)
        skin &= (r - np.minimum(g, b) > 15) & (np.abs(r - g) > 15)
        count = int(skin.sum())
        if count < self.params.min_area_px:
            return None
        ys, xs = np.nonzero(skin)
        x0, x1, y0, y1 = int(xs.min()), int(xs.max()) + 1, int(ys.min()), int(ys.max()) + 1
        return HandDetection(
            box_px=np.array([x0, y0, x1, y1], dtype=np.float64),
            wrist_px=np.array([(x0 + x1) / 2, y1], dtype=np.float64),
            contact=False,
            score=count / ((x1 - x0) * (y1 - y0)),
        )
'''

OBJECT_DETECTOR = '''\
"""$Class: a viewil object detector that finds one object by its colour."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydantic import Field
from view_core.errors import ShapeError
from view_core.interfaces import ObjectDetection, ObjectDetector
from view_core.params import Params

__all__ = ["$Class", "${Class}Params"]


class ${Class}Params(Params):
    """``$Class``'s parameters."""

    tag: str = Field("cup", min_length=1, description="the label of the detected object")
    red: int = Field(200, ge=0, le=255, description="the object's colour: red")
    green: int = Field(30, ge=0, le=255, description="the object's colour: green")
    blue: int = Field(30, ge=0, le=255, description="the object's colour: blue")
    tolerance: int = Field(60, ge=0, le=255, description="largest per-channel difference from the colour")
    min_area_px: int = Field(20, ge=1, le=100_000_000, description="fewest matching pixels that count as the object")


class $Class(ObjectDetector):
    """The box around every pixel within ``tolerance`` of the object's colour: one detection, or none.

    ``score`` is the fraction of the box those pixels cover.
    """

    Params: ClassVar[type[${Class}Params]] = ${Class}Params
    params: ${Class}Params  # validated from the keyword arguments by the base class's __init__

    def detect(self, rgb: np.ndarray) -> list[ObjectDetection]:
        """rgb: (H, W, 3) uint8 -> [the object] or []."""
        img = np.asarray(rgb)
        if img.ndim != 3 or img.shape[2] != 3:
            raise ShapeError(f"$Class.detect: expected an (H, W, 3) image, got shape {img.shape}")
        p = self.params
        colour = np.array([p.red, p.green, p.blue], dtype=np.int16)
        match = np.all(np.abs(img.astype(np.int16) - colour) <= p.tolerance, axis=2)
        count = int(match.sum())
        if count < p.min_area_px:
            return []
        ys, xs = np.nonzero(match)
        x0, x1, y0, y1 = int(xs.min()), int(xs.max()) + 1, int(ys.min()), int(ys.max()) + 1
        box = np.array([x0, y0, x1, y1], dtype=np.float64)
        return [ObjectDetection(tag=p.tag, box_px=box, score=count / ((x1 - x0) * (y1 - y0)))]
'''

RESIDUAL = '''\
"""$Class: a viewil residual that learns the mean offset between prior and solved waypoints."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pydantic import Field
from view_core.arrays import as_array
from view_core.checks import Seed, seed_sequence
from view_core.errors import ModelFileError, NotFittedError, ShapeError
from view_core.interfaces import Residual
from view_core.params import Params, parse_params

__all__ = ["$Class", "${Class}Params"]

_FORMAT = "$module"


class ${Class}Params(Params):
    """``$Class``'s parameters."""

    max_offset_m: float = Field(
        0.5, gt=0.0, le=5.0, description="each axis of the learned offset is clipped to +- this, metres"
    )


class $Class(Residual):
    """eta = the mean of (solved - prior) over the training pairs: one constant correction, like a calibration offset.

    The fit draws nothing at random; ``seed`` is checked and kept for the interface.
    """

    Params: ClassVar[type[${Class}Params]] = ${Class}Params

    def __init__(self, *, seed: Seed, **params: Any) -> None:
        self.params: ${Class}Params = parse_params("$Class", ${Class}Params, params)
        self.seed_sequence = seed_sequence(seed, owner="$Class")
        self._offset_m: np.ndarray | None = None

    def fit(self, priors_m: np.ndarray, solved_m: np.ndarray) -> dict[str, Any]:
        """priors_m, solved_m: (N, 3) paired waypoints, metres, N >= 1."""
        p = as_array("priors_m", priors_m, (None, 3))
        s = as_array("solved_m", solved_m, (p.shape[0], 3))
        if p.shape[0] == 0:
            raise ShapeError("$Class.fit: expected at least one waypoint pair, got none")
        limit = self.params.max_offset_m
        self._offset_m = np.clip((s - p).mean(axis=0), -limit, limit)
        rmse = float(np.sqrt(np.mean(np.sum((s - p - self._offset_m) ** 2, axis=1))))
        return {"n_pairs": int(p.shape[0]), "offset_m": self._offset_m.tolist(), "train_rmse_m": rmse}

    def predict(self, waypoints_m: np.ndarray) -> np.ndarray:
        """waypoints_m: (N, 3) -> eta: (N, 3), the same offset for every waypoint."""
        if self._offset_m is None:
            raise NotFittedError("$Class: call fit() or load() before predict()")
        w = as_array("waypoints_m", waypoints_m, (None, 3))
        return np.tile(self._offset_m, (w.shape[0], 1))

    def save(self, path: str | Path) -> None:
        """Write the model as JSON to ``path``."""
        if self._offset_m is None:
            raise NotFittedError("$Class: nothing to save before fit()")
        blob = {"format": _FORMAT, "params": self.params.model_dump(), "offset_m": self._offset_m.tolist()}
        Path(path).write_text(json.dumps(blob))

    @classmethod
    def load(cls, path: str | Path) -> $Class:
        """Read a model written by ``save``."""
        try:
            blob = json.loads(Path(path).read_text())
            if blob.get("format") != _FORMAT:
                raise ValueError(f"format {blob.get('format')!r}, expected {_FORMAT!r}")
            model = cls(seed=0, **blob["params"])
            model._offset_m = as_array("offset_m", blob["offset_m"], (3,))
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            message = f"$Class.load: {path} is not a model file of this plugin: {exc}"
            raise ModelFileError(message, path=path) from exc
        return model
'''

#: family -> its plugin template
TEMPLATES: dict[str, PluginTemplate] = {
    "compressors": PluginTemplate(
        summary="A compressor keeping every k-th sample", source=COMPRESSOR, bad_param="stride_samples=0"
    ),
    "samplers": PluginTemplate(
        summary="A farthest-point grasp-region sampler", source=SAMPLER, bad_param="tie_tol_m=-1.0"
    ),
    "optimizers": PluginTemplate(summary="A random-search optimizer", source=OPTIMIZER, bad_param="explore_prob=1.5"),
    "explorers": PluginTemplate(summary="An explorer replaying the prior", source=EXPLORER, bad_param="jitter_m=-0.01"),
    "robots": PluginTemplate(summary="A robot wrapping a tiny analytic world", source=ROBOT, bad_param="speed_mps=0.0"),
    "hand_detectors": PluginTemplate(
        summary="A colour-threshold hand detector", source=HAND_DETECTOR, bad_param="min_area_px=0"
    ),
    "object_detectors": PluginTemplate(
        summary="A colour-threshold object detector", source=OBJECT_DETECTOR, bad_param="tolerance=300"
    ),
    "residuals": PluginTemplate(summary="A mean-offset residual", source=RESIDUAL, bad_param="max_offset_m=0.0"),
}
