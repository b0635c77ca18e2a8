"""VIEW's explorer as published (Algorithms 3 and 4), viewil's method derived from it, and the "ours-bo" ablation,
which differs only in the grasp search.

Algorithm 4 searches "while task is not successful" on the reward it optimises: with ``task_objective = "reward"``
and a pixel reward, a task row is done when that reward's distance, in metres of the object's least visible motion,
is under ``freeze_m`` (``reward_distance_m``), not when the depth-based 3-D error is, which the pixel reward cannot
see along the camera's line of sight (``done_on``, docs/decisions.md#split.done_on). viewil
(``task_objective = "error"``) keeps the 3-D error for both.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any, ClassVar

import numpy as np

from view_core.interfaces import ExplorationProblem, Optimizer, Sampler, Seed
from view_core.model import Box, Feedback
from view_core.registry import Registry
from viewil_explore.grasp import BoxGraspSearch, CVTGraspSearch
from viewil_explore.params import SplitBOParams, ViewilParams, ViewParams
from viewil_explore.regions import cvt_centroids
from viewil_explore.split import SplitExplorer
from viewil_explore.task import reward_distance_m

__all__ = ["SplitBOExplorer", "ViewExplorer", "ViewilExplorer"]


class _DoneOnReward(SplitExplorer):
    """The paper's split: the done test measures the distance its task optimizers maximise (module docstring)."""

    def _done_errors(self, feedback: Feedback) -> np.ndarray:
        """The pixel reward's distance in metres when that is what the task optimizers maximise, else the 3-D error."""
        p = self.params
        if p.done_on == "objective" and p.task_objective == "reward" and self.problem.reward_unit == "px":
            distance = reward_distance_m(feedback)
            if distance is not None:
                return self._with_rest(feedback, distance)
        return super()._done_errors(feedback)


class ViewExplorer(_DoneOnReward):
    """VIEW as published: quality-diversity grasp search over B's CVT regions, then per-waypoint task optimisation.

    Parameters: ``ViewParams`` (the split's ``SplitParams`` and the grasp search's own), whose defaults are the
    paper's (Algorithms 3-4, appendix A; values the paper leaves open and where each comes from:
    docs/decisions.md, ``view.*`` and ``split.*``).
    """

    Params: ClassVar[type[ViewParams]] = ViewParams
    params: ViewParams

    def __init__(self, problem: ExplorationProblem, *, registry: Registry, seed: Seed, **params: Any) -> None:
        super().__init__(problem, registry=registry, seed=seed, **params)
        p = self.params
        cvt_seq, sampler_seq, rng_seq = self._grasp_seq.spawn(3)
        self._cvt_seq = cvt_seq
        self.sampler: Sampler = registry.create(Sampler, p.sampler, seed=sampler_seq, **(p.sampler_params or {}))
        self._rng = np.random.default_rng(rng_seq)

    @cached_property
    def centroids(self) -> np.ndarray:
        """(n_regions, 3) B's CVT centroids, computed on first use (seeded: the same whenever that is)."""
        p = self.params
        return cvt_centroids(
            self.box, n_regions=p.n_regions, n_samples=p.n_samples, seed=self._cvt_seq, n_init=p.kmeans_n_init
        )

    @property
    def probes(self) -> np.ndarray:
        """(P, 3) metres, what the grasp search asks before anything else, in order: the object probe moved by each
        of ``probe_steps_m`` (or none) either way along the gripper's closing axis and by each of
        ``probe_side_steps_m`` (or none) either way across it, horizontally, in rings outward: ring k holds the
        points whose larger step index on the two axes is k (the object probe is ring 0; the first steps, alone and
        together, ring 1), each ring across-major (no side step, then each side step either way). Each is clipped
        into B; a point that B's edge makes equal to an earlier one, to rollout 1's grasp point
        (``replay_grasp_m``, tried) or to the prior's (the search's origin), is left out. (0, 3) without
        ``object_first`` (docs/decisions.md#split.probe_steps_m).
        """
        first = self.first_probe
        if first is None:
            return np.zeros((0, 3))
        p = self.params
        closing = np.asarray(p.probe_axis, dtype=np.float64)
        closing = closing / np.linalg.norm(closing)
        side = np.cross([0.0, 0.0, 1.0], closing)
        side = side / np.linalg.norm(side)

        def both_ways(steps: tuple[float, ...]) -> list[tuple[int, float]]:
            """(ring, offset): 0 for no step, k for the k-th step either way."""
            return [(0, 0.0)] + [(k, sign * step) for k, step in enumerate(steps, 1) for sign in (1.0, -1.0)]

        grid = [
            (max(ka, kc), a, c) for ka, a in both_ways(p.probe_side_steps_m) for kc, c in both_ways(p.probe_steps_m)
        ]
        tried = [self.replay_grasp_m, self._prior[self._g]]  # rollout 1's, and the search's origin
        points: list[np.ndarray] = []
        for _ring, a, c in sorted(grid, key=lambda t: t[0]):  # stable: within a ring, across-major as built
            x = self.box.clip(first + a * side + c * closing)
            if not any(np.allclose(x, y, rtol=0.0, atol=1e-9) for y in tried + points):
                points.append(x)
        return np.array(points).reshape(-1, 3)

    def _local_optimizer(self, bounds: Box, x0: np.ndarray) -> Optimizer:
        return self._optimizer(self.params.local_optimizer, dict(self.params.local_optimizer_params or {}), bounds, x0)

    def _grasp_search(self, r0: float) -> CVTGraspSearch:
        """The QD search from R_0 = ``r0``, rollout 1's reward; when rollout 1 grasped at the object probe
        (``replay_grasp``), the probe joins the visited set and the prior's grasp point, the paper's origin, is asked
        after the probes around it: its reward is R_0 (docs/decisions.md#split.replay_grasp).
        """
        p = self.params
        prior_grasp = self._prior[self._g]
        deferred = not np.allclose(self.replay_grasp_m, prior_grasp, rtol=0.0, atol=1e-9)
        return CVTGraspSearch(
            box=self.box,
            centroids=lambda: self.centroids,
            origin_m=prior_grasp,
            origin_reward=None if deferred else r0,
            known=[(self.replay_grasp_m, r0)] if deferred else (),
            reward_scale=None if p.variation_scale == "max" else "r0",
            sampler=self.sampler,
            make_optimizer=self._local_optimizer,
            rng=self._rng,
            alpha=p.alpha,
            gamma=p.gamma,
            epsilon_m=p.epsilon_m,
            objective=p.local_objective,
            first_m=self.probes,
        )


class SplitBOExplorer(_DoneOnReward):
    """The "ours-bo" ablation: VIEW's split and task phase, but the grasp is one plain optimizer over B.

    The grasp optimizer starts at the prior's grasp point (its value is known from rollout 1, so it is told without
    a second rollout), or at the object's estimate with ``object_first``. No CVT, no sampler, no probes around the
    object's estimate. Parameters: ``SplitBOParams``.
    """

    Params: ClassVar[type[SplitBOParams]] = SplitBOParams
    params: SplitBOParams

    def _grasp_search(self, r0: float) -> BoxGraspSearch:
        origin = self.replay_grasp_m
        probe = self.first_probe
        x0 = origin if probe is None else probe
        p = self.params
        opt = self._optimizer(p.grasp_optimizer, dict(p.grasp_optimizer_params or {}), self.box, x0)
        return BoxGraspSearch(optimizer=opt, origin_m=origin, origin_reward=r0)


class ViewilExplorer(ViewExplorer):
    """viewil's method, derived from VIEW: the same explorer with ``VIEWIL_DEPARTURES`` as its defaults.

    Each departure is one parameter, so a campaign can switch any of them back to the paper's value
    (campaigns/departures.toml measures each one's effect). Parameters: ``ViewilParams``.
    """

    Params: ClassVar[type[ViewParams]] = ViewilParams
