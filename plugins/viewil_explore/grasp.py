"""The grasp-phase searches (paper section 4.3, Algorithm 3) and the formulas they use.

A search is asked for one grasp waypoint at a time and told the grasp reward R there (the reward at row g+1 of the
grasp plan); the explorer around it decides when the grasp is solved (the robot holds the object at row g+1).
Both searches start from the prior's grasp point, already tried by the first rollout with reward R_0. The ask/tell
order is the core's (``view_core.asktell``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Literal

import numpy as np

from view_core.arrays import as_array
from view_core.asktell import AskTell
from view_core.errors import AskTellOrderError, ConfigError, PluginContractError
from view_core.interfaces import Optimizer, Sampler
from view_core.model import Box
from viewil_explore.regions import local_box

__all__ = ["BoxGraspSearch", "CVTGraspSearch", "GraspSearch", "exploit_weights", "explore_probability", "seeded_ask"]

#: makes an optimizer on ``bounds`` whose first ask is ``x0`` (the registry-backed factory of the explorer)
OptimizerFactory = Callable[[Box, np.ndarray], Optimizer]


def explore_probability(alpha: float, sigma_max: float) -> float:
    """p_explore = clip(alpha / sigma_max, 0, 1); no variation yet (sigma_max = 0) -> 1: nothing to exploit.

    See docs/decisions.md#grasp.explore_probability.
    """
    if sigma_max <= 0:
        return 1.0
    return float(np.clip(alpha / sigma_max, 0.0, 1.0))


def exploit_weights(gamma: float, variation: np.ndarray) -> np.ndarray:
    """Eq. 4: p_i = softmax(gamma * sigma_i), sigma_i = |R_i - R_0| / max_j |R_j - R_0| (all 0 -> uniform)."""
    v = np.abs(np.asarray(variation, dtype=np.float64))
    top = float(v.max())
    sigma = v / top if top > 0 else np.zeros_like(v)
    z = gamma * sigma
    w = np.exp(z - z.max())
    return w / w.sum()


def seeded_ask(optimizer: Optimizer, known_x: np.ndarray, known_value: float) -> np.ndarray:
    """The optimizer's first point worth a rollout.

    A fresh optimizer's first ask is its ``x0`` (the contract); when that is ``known_x``, whose value is already
    known, it is told at once and asked again, so no rollout repeats a tried point (docs/decisions.md#grasp.seeded_ask).
    """
    x = optimizer.ask()
    if np.allclose(x, known_x, rtol=0.0, atol=1e-9):
        optimizer.tell(x, known_value)
        x = optimizer.ask()
    return x


class GraspSearch(AskTell, ABC):
    """What the split explorers drive in the grasp phase: ``ask() -> (3,)`` grasp candidate, ``tell(reward)``."""

    @abstractmethod
    def ask(self) -> np.ndarray:
        """(3,) the next grasp candidate, metres."""

    @abstractmethod
    def tell(self, reward: float) -> None:
        """The grasp reward R at the pending candidate."""


class CVTGraspSearch(GraspSearch):
    """VIEW's quality-diversity grasp search: high-level CVT regions, low-level local optimisation.

    Each ask draws u from ``rng``: with probability p_explore (``explore_probability(alpha, sigma_max)``,
    sigma_max = max_i |R_i - R_0| / ``reward_scale`` over visited points; with ``reward_scale=None`` the paper's
    sigma, normalised by its own maximum, so sigma_max is 1 once any point changed the reward) the sampler picks an
    unvisited
    centroid; otherwise a visited point is drawn with ``exploit_weights(gamma, R_i - R_0)`` and a local optimizer
    (``make_optimizer`` on its ``epsilon_m`` box within B, x0 = that point) proposes near it. The local optimizer
    is kept while the draws keep choosing the same centre and replaced when another is drawn. The local optimizer
    maximises R (``objective="reward"``, the paper) or |R - R_0| (``"variation"``,
    docs/decisions.md#view.local_objective); a local point whose value beats its centre's joins the visited set as a
    new candidate centre. Once every centroid is visited, every ask exploits.

    centroids: (M, 3) metres, or a zero-argument function returning them, called at the first exploration, so a
    search that the first candidate ends never runs k-means (docs/decisions.md#grasp.lazy_centroids). origin_m: (3,)
    the prior's grasp point, metres, with reward ``origin_reward`` (R_0); None: not rolled out yet, so it is asked
    after ``first_m`` and its reward becomes R_0 (docs/decisions.md#split.replay_grasp). first_m: (P, 3), (3,) or
    None, points asked in order before anything else (the object's grasp estimate and the probes around it:
    docs/decisions.md#split.object_first, #split.probe_steps_m), each of which then joins the visited set like an
    explored centroid; ``known``: (point, reward) pairs already rolled out, which join it at once.
    ``reward_scale``: a number, None (the paper's sigma) or "r0" (|R_0|, 1 where R_0 is 0).
    """

    def __init__(
        self,
        *,
        box: Box,
        centroids: np.ndarray | Callable[[], np.ndarray],
        origin_m: np.ndarray,
        origin_reward: float | None,
        reward_scale: float | Literal["r0"] | None,
        sampler: Sampler,
        make_optimizer: OptimizerFactory,
        rng: np.random.Generator,
        alpha: float,
        gamma: float,
        epsilon_m: float,
        objective: str = "reward",
        first_m: np.ndarray | None = None,
        known: Sequence[tuple[np.ndarray, float]] = (),
    ) -> None:
        self.box = box
        first = (
            np.zeros((0, 3))
            if first_m is None
            else as_array("CVTGraspSearch.first_m", np.atleast_2d(np.asarray(first_m, dtype=np.float64)), (None, 3))
        )
        self._first = [box.clip(row) for row in first]
        self._centroids = centroids
        self._pool: list[np.ndarray] | None = None
        self._points = [np.asarray(origin_m, dtype=np.float64)]
        self._rewards = [np.nan if origin_reward is None else float(origin_reward)]
        self._origin_pending = origin_reward is None
        for x, r in known:
            self._points.append(np.asarray(x, dtype=np.float64))
            self._rewards.append(float(r))
        self._scale_by_r0 = reward_scale == "r0"
        self._scale: float | None = None if reward_scale is None or self._scale_by_r0 else float(reward_scale)
        if self._scale_by_r0 and not self._origin_pending:
            self._resolve_scale()
        self._sampler = sampler
        self._make = make_optimizer
        self._rng = rng
        self.alpha, self.gamma, self.epsilon_m = float(alpha), float(gamma), float(epsilon_m)
        self._centre: int | None = None
        self._local: Optimizer | None = None
        self._step: tuple[str, int, np.ndarray] | None = None
        self.last_mode: str | None = None
        if objective not in ("reward", "variation"):
            raise ConfigError(f"CVTGraspSearch.objective: expected 'reward' or 'variation', got {objective!r}")
        self.objective = objective

    # state, read-only views for callers and tests -------------------------------------------------------------
    def _resolve_scale(self) -> None:
        r0 = self._rewards[0]
        self._scale = abs(r0) if r0 != 0 else 1.0

    @property
    def visited(self) -> np.ndarray:
        """(V, 3) visited high-level points, the prior's grasp point first (its reward NaN until it is asked, when
        R_0 is not known at the start).
        """
        return np.array(self._points)

    @property
    def visited_rewards(self) -> np.ndarray:
        """(V,) their rewards, R_0 first."""
        return np.array(self._rewards)

    @property
    def unvisited(self) -> np.ndarray:
        """(U, 3) centroids not tried yet."""
        return np.array(self._unvisited).reshape(-1, 3)

    @property
    def _unvisited(self) -> list[np.ndarray]:
        if self._pool is None:
            c = self._centroids() if callable(self._centroids) else self._centroids
            self._pool = [np.asarray(row, dtype=np.float64) for row in np.asarray(c, dtype=np.float64)]
        return self._pool

    @property
    def centre(self) -> np.ndarray | None:
        """(3,) the current local search's centre, or None before the first exploitation."""
        return None if self._centre is None else self._points[self._centre].copy()

    @property
    def centre_index(self) -> int | None:
        """Row of the current centre in ``visited``, or None before the first exploitation."""
        return self._centre

    @property
    def local_bounds(self) -> Box | None:
        return None if self._local is None else local_box(self.centre, self.epsilon_m, self.box)  # type: ignore[arg-type]

    def variation(self) -> np.ndarray:
        """(V,) |R_i - R_0| over visited points, reward units."""
        r = np.array(self._rewards)
        return np.abs(r - r[0])

    def _value(self, reward: float) -> float:
        """What the local optimizer maximises: R, or |R - R_0| with objective "variation"."""
        return abs(reward - self._rewards[0]) if self.objective == "variation" else reward

    def p_explore(self) -> float:
        top = float(self.variation().max())
        sigma_max = (1.0 if top > 0 else 0.0) if self._scale is None else top / self._scale
        return explore_probability(self.alpha, sigma_max)

    # ask / tell -----------------------------------------------------------------------------------------------
    def ask(self) -> np.ndarray:
        """(3,) the next grasp candidate, metres."""
        self._begin_ask()
        if self._first:
            self.last_mode = "first"
            return self._asked("explore", -1, self._first[0].copy())
        if self._origin_pending:
            self.last_mode = "origin"
            return self._asked("origin", 0, self._points[0].copy())
        explore = self._rng.random() < self.p_explore()
        if explore and self._unvisited:
            row = self._sampler.select(self.unvisited, self.visited)
            if not 0 <= row < len(self._unvisited):
                raise PluginContractError(
                    f"sampler {type(self._sampler).__name__} returned row {row} of {len(self._unvisited)} unvisited "
                    "centroids"
                )
            self.last_mode = "explore"
            return self._asked("explore", row, self._unvisited[row].copy())
        centre = int(self._rng.choice(len(self._points), p=exploit_weights(self.gamma, self.variation())))
        if self._local is None or centre != self._centre:
            self._centre = centre
            point = self._points[centre]
            self._local = self._make(local_box(point, self.epsilon_m, self.box), point)
            x = seeded_ask(self._local, point, self._value(self._rewards[centre]))
        else:
            x = self._local.ask()
        self.last_mode = "exploit"
        return self._asked("exploit", centre, np.array(x, dtype=np.float64))

    def _asked(self, mode: str, index: int, x: np.ndarray) -> np.ndarray:
        self._step = (mode, index, x)
        return np.array(self._hold(x), dtype=np.float64)

    def tell(self, reward: float) -> None:
        """The grasp reward R at the pending candidate."""
        self._take_told()
        assert self._step is not None
        mode, index, x = self._step
        r = float(reward)
        if mode == "origin":
            self._rewards[0] = r
            self._origin_pending = False
            if self._scale_by_r0:
                self._resolve_scale()
            return
        if mode == "explore":
            if index < 0:
                del self._first[0]
            else:
                del self._unvisited[index]
            self._points.append(x)
            self._rewards.append(r)
            return
        if self._local is None:
            raise AskTellOrderError("CVTGraspSearch: an exploit step is pending without a local optimizer")
        value = self._value(r)
        self._local.tell(x, value)
        if value > self._value(self._rewards[index]):
            self._points.append(np.array(x, dtype=np.float64))
            self._rewards.append(r)


class BoxGraspSearch(GraspSearch):
    """One optimizer over the whole box B, started at the prior's grasp point (the "ours-bo" ablation)."""

    def __init__(self, *, optimizer: Optimizer, origin_m: np.ndarray, origin_reward: float) -> None:
        self._opt = optimizer
        self._first: tuple[np.ndarray, float] | None = (np.asarray(origin_m, dtype=np.float64), float(origin_reward))

    def ask(self) -> np.ndarray:
        """(3,) the next grasp candidate, metres."""
        self._begin_ask()
        if self._first is not None:
            x = seeded_ask(self._opt, *self._first)
            self._first = None
        else:
            x = self._opt.ask()
        return np.array(self._hold(np.asarray(x, dtype=np.float64)))

    def tell(self, reward: float) -> None:
        """The grasp reward R at the pending candidate."""
        self._opt.tell(self._take_told(), float(reward))
