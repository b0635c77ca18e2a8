"""Distortions of a demonstration's hand path, standing in for extraction error (paper section 5).

Both models distort the *dense* prior, before compression, so every compressor and explorer in a study sees the same
distorted prior for the same seed. The start is never moved: the robot always begins from its own home
(docs/decisions.md#noise.start_fixed).

- ``gaussian``: per-axis N(0, sigma^2) offsets drawn at every demonstrated waypoint after the start (the
  demonstration's keyframes) and interpolated linearly in time between them, so each waypoint is off by a Gaussian
  vector and the path stays piecewise linear, so SQUISH-E still finds its corners
  (docs/decisions.md#noise.gaussian_keyframes). Offsets are drawn from the trial's generator, so they differ per seed.
- ``tanh``: the paper's consistent field eta(x) = scale * tanh((x - C) / lambda) (eq. 5): a function of position,
  the same for every task in the workspace, which is what lets a residual learn it (docs/decisions.md#noise.tanh_field).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from view_core.arrays import as_array
from view_core.errors import ShapeError
from view_core.model import Demonstration, Prior

__all__ = ["NoiseModel", "GaussianNoise", "TanhField", "make_noise"]


class NoiseModel:
    """Turns a demonstration's prior into a distorted prior."""

    def distort(self, demo: Demonstration, rng: np.random.Generator) -> Prior:
        raise NotImplementedError


@dataclass(frozen=True, kw_only=True)
class NoNoise(NoiseModel):
    def distort(self, demo: Demonstration, rng: np.random.Generator) -> Prior:
        return demo.prior


@dataclass(frozen=True, kw_only=True)
class GaussianNoise(NoiseModel):
    """std_m: the per-axis standard deviation, metres (the paper's "noise variance" axis: 0.05-0.25 m)."""

    std_m: float

    def __post_init__(self) -> None:
        if not self.std_m >= 0:
            raise ShapeError(f"GaussianNoise.std_m: expected >= 0, got {self.std_m}")

    def offsets(self, demo: Demonstration, rng: np.random.Generator) -> np.ndarray:
        """(N, 3) offsets for every dense sample: zero at the start, N(0, std^2) at each later keyframe."""
        t = demo.prior.hand.times_s
        keys = np.asarray(demo.keyframes, dtype=np.int64)
        knots_t = t[keys]
        knots = np.zeros((keys.shape[0], 3))
        knots[1:] = rng.normal(0.0, self.std_m, size=(keys.shape[0] - 1, 3))
        return np.stack([np.interp(t, knots_t, knots[:, a]) for a in range(3)], axis=1)

    def distort(self, demo: Demonstration, rng: np.random.Generator) -> Prior:
        return demo.prior.with_hand_positions(demo.prior.hand.positions_m + self.offsets(demo, rng))


@dataclass(frozen=True, kw_only=True)
class TanhField(NoiseModel):
    """eta(x) = scale_m * tanh((x - centre_m) / length_m), per axis.

    centre_m, length_m, scale_m: (3,) metres, robot base frame. The defaults were fitted (random search) so that
    over the simulated world's workspace the distortions span the paper's range, 4-30 cm
    (docs/decisions.md#noise.tanh_field).
    """

    centre_m: np.ndarray = field(default_factory=lambda: np.array([0.213, -0.281, 0.082]))
    length_m: np.ndarray = field(default_factory=lambda: np.array([0.378, 0.655, 0.217]))
    scale_m: np.ndarray = field(default_factory=lambda: np.array([0.142, 0.198, 0.243]))

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre_m", as_array("TanhField.centre_m", self.centre_m, (3,)))
        length = as_array("TanhField.length_m", self.length_m, (3,))
        if np.any(length <= 0):
            raise ShapeError(f"TanhField.length_m: expected > 0, got {length.tolist()}")
        object.__setattr__(self, "length_m", length)
        object.__setattr__(self, "scale_m", as_array("TanhField.scale_m", self.scale_m, (3,)))

    def eta(self, points_m: np.ndarray) -> np.ndarray:
        """points_m: (N, 3) -> (N, 3) distortion, metres."""
        return self.scale_m * np.tanh((np.asarray(points_m) - self.centre_m) / self.length_m)

    def distort(self, demo: Demonstration, rng: np.random.Generator) -> Prior:
        p = demo.prior.hand.positions_m
        out = p + self.eta(p)
        out[0] = p[0]
        return demo.prior.with_hand_positions(out)


def make_noise(model: Literal["none", "gaussian", "tanh"], *, std_m: float = 0.0) -> NoiseModel:
    """Noise model by name; ``std_m`` is the Gaussian sigma (ignored by the others)."""
    if model == "none":
        return NoNoise()
    if model == "gaussian":
        return GaussianNoise(std_m=std_m)
    if model == "tanh":
        return TanhField()
    raise ShapeError(f"noise model: expected one of none, gaussian, tanh; got {model!r}")
