"""Inputs the checkers feed plugins: synthetic trajectories, a trivial compressor, test images (and frames with the
segmentation a simulator would give them) and an exploration problem recorded in the fake world.

Everything here is a pure function of its arguments (seeded), so a checker sees the same inputs on every run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from pydantic import Field

from view_core.config import LearnConfig
from view_core.errors import ShapeError
from view_core.interfaces import Compressor, ExplorationProblem
from view_core.learn import observed, prepare_prior
from view_core.model import Feedback, Plan, Prior, Scene, TaskKind, Trajectory
from view_core.params import Params
from view_core.recording import HAND_LABEL, HAND_PALM_LABEL, Frame
from view_core.reward import RewardModel
from view_core.split import split_prior
from view_core.testing.fake_world import FakeWorld

__all__ = [
    "synthetic_trajectories",
    "keep_every_k",
    "KeepEveryK",
    "KeepEveryKParams",
    "ExplorationBench",
    "exploration_bench",
    "detector_images",
    "detector_frames",
    "DETECTOR_LABELS",
    "BACKGROUND_RGB",
    "SKIN_RGB",
    "RED_RGB",
    "BLUE_RGB",
]

#: colours of the test images, uint8 RGB: a grey table, a skin-toned "hand", a red "cup", a blue "block"
BACKGROUND_RGB = (110, 110, 110)
SKIN_RGB = (224, 172, 138)
RED_RGB = (200, 30, 30)
BLUE_RGB = (30, 60, 200)
#: the segmentation ids of the test images' shapes: the hand's rectangle, its disc (the palm), the cup, the block
DETECTOR_LABELS: dict[int, str] = {1: HAND_LABEL, 2: HAND_PALM_LABEL, 3: "cup", 4: "block"}
_HAND, _PALM, _CUP, _BLOCK = 1, 2, 3, 4


def _trajectory(times_s: np.ndarray, positions_m: np.ndarray, contact: np.ndarray) -> Trajectory:
    c = np.asarray(contact, dtype=bool)
    return Trajectory(times_s=times_s, positions_m=positions_m, contact=c, gripper=c.astype(np.float64))


def synthetic_trajectories(seed: int = 0) -> dict[str, Trajectory]:
    """Hand paths a compressor must handle, by description.

    "2 samples": the shortest trajectory with a start and an end; "still": a hand that never moves (10 samples);
    "contact changes": 40 samples at 20 Hz, two contact runs (grasp, release, regrasp); "long": 2000 samples at
    ~100 Hz with jittered timestamps, a smooth wandering path and one contact run.
    """
    rng = np.random.default_rng(seed)
    out: dict[str, Trajectory] = {}
    out["2 samples"] = _trajectory(
        np.array([0.0, 0.05]), np.array([[0.3, 0.0, 0.5], [0.5, 0.1, 0.1]]), np.array([False, True])
    )
    out["still"] = _trajectory(np.arange(10) * 0.05, np.tile([0.4, -0.1, 0.2], (10, 1)), np.zeros(10, dtype=bool))
    n = 40
    s = np.linspace(0.0, 1.0, n)
    path = np.stack([0.3 + 0.3 * s, 0.2 * np.sin(3.0 * s), 0.5 - 0.4 * np.abs(np.sin(np.pi * 2.0 * s))], axis=1)
    contact = np.zeros(n, dtype=bool)
    contact[12:23] = True
    contact[30:36] = True
    out["contact changes"] = _trajectory(np.arange(n) * 0.05, path, contact)
    n = 2000
    times = np.cumsum(np.full(n, 0.01) + rng.uniform(-0.002, 0.002, n))
    steps = rng.normal(0.0, 0.002, (n, 3))
    kernel = np.ones(25) / 25.0
    smooth = np.stack([np.convolve(steps[:, a], kernel, mode="same") for a in range(3)], axis=1)
    walk = np.array([0.45, 0.0, 0.3]) + np.cumsum(smooth, axis=0)
    contact = np.zeros(n, dtype=bool)
    contact[700:1500] = True
    out["long"] = _trajectory(times - times[0], walk, contact)
    return out


def keep_every_k(trajectory: Trajectory, k: int) -> np.ndarray:
    """Every ``k``-th sample, the contact changes and the last sample: (K,) int64, strictly increasing, from 0.

    The contact changes are the first and last sample of each contact run and the first free sample after it (the
    grasp, the release and where the hand is free again), as SQUISH-E forces them in VIEW.
    """
    n = len(trajectory)
    edges = np.diff(np.concatenate([[False], np.asarray(trajectory.contact, dtype=bool), [False]]).astype(np.int8))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    kept = np.concatenate([np.arange(0, n, k), starts, ends, ends + 1, [n - 1]])
    return np.unique(kept[kept < n]).astype(np.int64)


class KeepEveryKParams(Params):
    """``KeepEveryK``'s parameters."""

    stride_samples: int = Field(1000, ge=1, description="keep every this many samples (besides contact changes)")


class KeepEveryK(Compressor):
    """The trivial compressor of ``keep_every_k``; with the default stride it keeps the contact changes, the start
    and the end, i.e. the keyframes of a fake-world demonstration.
    """

    Params: ClassVar[type[KeepEveryKParams]] = KeepEveryKParams
    params: KeepEveryKParams  # validated from the keyword arguments by Compressor.__init__

    def compress(self, trajectory: Trajectory) -> np.ndarray:
        return keep_every_k(trajectory, self.params.stride_samples)


@dataclass(frozen=True, kw_only=True)
class ExplorationBench:
    """A subtask to explore and the world that scores its plans.

    world: a connected FakeWorld; scene: where the cup stands; prior: the compressed, distorted prior;
    problem: its first subtask's ExplorationProblem; reward: the learn loop's reward model for the world's camera;
    camera_bias_m: (3,) the camera's 3-D bias on the prior's object track and on every observed rollout, metres.
    """

    world: FakeWorld
    scene: Scene
    prior: Prior
    problem: ExplorationProblem
    reward: RewardModel
    camera_bias_m: np.ndarray

    def feedback(self, plan: Plan) -> Feedback:
        """Reset the scene, execute ``plan`` (rows of the subtask, which starts the prior) and score it."""
        self.world.reset(seed=0, scene=self.scene)
        rollout = observed(self.world.execute(plan), self.camera_bias_m)
        return self.reward.feedback(self.prior.obj, plan, rollout)

    def prior_plan(self) -> Plan:
        """The subtask's prior replayed as it is, clipped into the workspace."""
        hand = self.problem.subtask.prior.hand
        pos = self.problem.workspace.clip(np.asarray(hand.positions_m))
        return Plan(positions_m=pos, gripper=hand.gripper, index=np.arange(len(hand)))


def exploration_bench(
    *,
    task: TaskKind = "pick",
    noise_std_m: float = 0.02,
    object_noise_std_m: float = 0.01,
    seed: int = 0,
    stride_samples: int = 1000,
) -> ExplorationBench:
    """Record a ``task`` demonstration in the fake world and build the learn loop's problem for its first subtask.

    The prior is distorted as the learn loop distorts it (``view_core.learn.prepare_prior``): Gaussian noise of
    ``noise_std_m`` per axis on the hand, a camera bias of ``object_noise_std_m`` per axis on the object track and
    the observed rollouts; it is compressed by ``KeepEveryK(stride_samples)`` and split by ``split_prior``.
    """
    seq_scene, seq_demo, seq_noise, seq_object = np.random.SeedSequence(seed).spawn(4)
    world = FakeWorld()
    world.connect()
    scene = world.sample_scene(task, np.random.default_rng(seq_scene))
    world.reset(seed=seed, scene=scene)
    demo = world.demonstrate(task, scene, np.random.default_rng(seq_demo))
    config = LearnConfig(
        task=task,
        robot="fake-world",
        compressor="keep-every-k",
        noise_model="gaussian" if noise_std_m > 0 else "none",
        noise_std_m=noise_std_m,
        object_noise_std_m=object_noise_std_m,
    )
    compressor = KeepEveryK(stride_samples=stride_samples)
    prior, _kept, bias = prepare_prior(
        config, demo, compressor, None, np.random.default_rng(seq_noise), np.random.default_rng(seq_object)
    )
    subtask = split_prior(prior)[0]
    if subtask.offset != 0:  # pragma: no cover - the first subtask always starts the prior
        raise ShapeError(f"exploration_bench: the first subtask starts at row {subtask.offset}, expected 0")
    camera = world.camera
    reward = RewardModel(unit="px", max_px=camera.diagonal_px / 2)
    problem = ExplorationProblem(subtask=subtask, workspace=world.workspace, reward_unit="px")
    return ExplorationBench(
        world=world, scene=scene, prior=prior, problem=problem, reward=reward, camera_bias_m=np.asarray(bias)
    )


class _Canvas:
    """An image and its label image, painted together so that each pixel's id names the shape it shows."""

    def __init__(self, height: int, width: int) -> None:
        self.rgb = np.empty((height, width, 3), dtype=np.uint8)
        self.rgb[:] = BACKGROUND_RGB
        self.ids = np.zeros((height, width), dtype=np.uint16)

    def rect(self, rows: slice, cols: slice, rgb: tuple[int, int, int], label: int) -> None:
        self.rgb[rows, cols] = rgb
        self.ids[rows, cols] = label

    def disc(self, centre: tuple[float, float], radius: float, rgb: tuple[int, int, int], label: int) -> None:
        h, w = self.ids.shape
        yy, xx = np.mgrid[0:h, 0:w]
        inside = (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2 <= radius**2
        self.rgb[inside] = rgb
        self.ids[inside] = label


def _detector_scenes(seed: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The test scenes by name (``detector_images``): rgb (H, W, 3) uint8, ids (H, W) uint16 (``DETECTOR_LABELS``)."""
    rng = np.random.default_rng(seed)
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    out["black"] = (np.zeros((96, 128, 3), dtype=np.uint8), np.zeros((96, 128), dtype=np.uint16))
    scene = _Canvas(96, 128)
    scene.rect(slice(20, 50), slice(30, 52), SKIN_RGB, _HAND)
    scene.disc((41, 55), 10, SKIN_RGB, _PALM)
    scene.rect(slice(40, 70), slice(52, 72), RED_RGB, _CUP)
    scene.rect(slice(60, 80), slice(95, 115), BLUE_RGB, _BLOCK)
    out["scene"] = (scene.rgb, scene.ids)
    edge = _Canvas(120, 80)
    edge.rect(slice(95, 120), slice(55, 80), RED_RGB, _CUP)
    edge.rect(slice(100, 120), slice(30, 50), SKIN_RGB, _HAND)
    edge.rect(slice(0, 15), slice(70, 80), BLUE_RGB, _BLOCK)
    out["edge"] = (edge.rgb, edge.ids)
    out["noise"] = (rng.integers(0, 256, (64, 96, 3), dtype=np.uint8), np.zeros((64, 96), dtype=np.uint16))
    out["tiny"] = (np.full((1, 1, 3), 255, dtype=np.uint8), np.zeros((1, 1), dtype=np.uint16))
    return out


def detector_images(seed: int = 0) -> dict[str, np.ndarray]:
    """RGB frames (H, W, 3) uint8 a detector must handle, by description (non-square, so swapped axes show).

    "black": nothing to find (96 x 128); "scene": a grey table with a skin-toned hand (rectangle and disc), a red
    cup touching it and a blue block (96 x 128); "edge": the same objects cut by the right and bottom borders
    (120 x 80); "noise": uniform noise (64 x 96); "tiny": a 1 x 1 frame.
    """
    return {name: rgb for name, (rgb, _) in _detector_scenes(seed).items()}


def detector_frames(seed: int = 0) -> dict[str, Frame]:
    """``detector_images`` as recording ``Frame``s (index 0, time 0, no depth: all NaN) that carry the segmentation a
    simulator would give them: ids ``DETECTOR_LABELS`` exactly under each painted shape ("hand", "hand_palm" for
    the disc, "cup", "block"), 0 elsewhere and everywhere in "black", "noise" and "tiny".
    """
    return {
        name: Frame(
            index=0,
            time_s=0.0,
            rgb=rgb,
            depth_m=np.full(ids.shape, np.nan, dtype=np.float32),
            segmentation=ids,
            segmentation_labels=dict(DETECTOR_LABELS),
        )
        for name, (rgb, ids) in _detector_scenes(seed).items()
    }
