"""WHIRL (Bahl et al., RSS 2022) as the VIEW paper re-implemented it (appendix "Challenges with WHIRL").

WHIRL has no public code; this follows the VIEW paper's description of its re-implementation. The policy is a VAE
(four linear layers, trained with a reconstruction and a KL term, ``viewil_whirl.vae``) over *corrections* to the
prior's waypoints: every row after the start, flattened, d = 3 (n - 1) metres. WHIRL's own reward (inpainted
video embeddings) is replaced, as in the paper, by VIEW's object reward (``Feedback.rewards``;
docs/decisions.md#whirl.reward).

One iteration is one batch of ``batch_size`` rollouts, executed one per ask:

1. each correction of the batch comes from the task-policy VAE, or with probability ``explore_prob`` from the
   exploration VAE (z ~ N(0, I), decoded, plus the decoder's learned noise); the batch is drawn when the previous
   one finishes, so an ask only builds a plan;
2. when the batch's last rollout is told, its rollouts are ranked by their return (the sum of the plan rows'
   rewards) and the task VAE is refitted on the top ``elite_count``;
3. the exploration VAE is refitted on the ``elite_count`` rollouts so far that changed the scene most: the largest
   summed |r_i - r_prior| over rows, where r_prior are the rewards of the prior's own replay (a missed grasp changes
   nothing, a knock or a carrying grasp does: docs/decisions.md#whirl.scene_change).

The first batch starts with the prior itself (correction 0, whose rewards are the reference for the scene change:
docs/decisions.md#whirl.prior_first) and draws the rest from the initial task VAE, which samples exactly
N(0, init_std_m^2 I) (see ``CorrectionVAE.prior``); the exploration VAE exists from the first refit on, so the first
batch has no exploration draws. Ties in a ranking are broken in a seeded random order, so a plateau of equal rewards
does not always elect the earliest rollouts (docs/decisions.md#whirl.ranking_ties).

There is no grasp/task split: every plan covers the whole subtask, and ``phase`` is always "task". Done when one
rollout holds the object at row g+1 and has its last row (where the object ends) under ``freeze_m`` object error
(and, where the demonstrated object rests, within ``rest_m`` of its height: ``Feedback.solved_from``), the test the
split explorers and the unified-BO baseline use, so the comparison is about the search, not the
criterion (docs/decisions.md#whirl.freeze_m). The learn
loop caps the rollouts at its budget (docs/decisions.md#learn.budget).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch
from pydantic import Field, model_validator

from view_core.interfaces import ExplorationProblem, Explorer, Seed
from view_core.model import Feedback, Phase, Plan
from view_core.params import Params
from view_core.registry import Registry
from viewil_whirl.vae import CorrectionVAE

__all__ = ["WhirlExplorer", "WhirlParams"]


class WhirlParams(Params):
    """``WhirlExplorer``'s parameters (why each default: the ``whirl.*`` entries of docs/decisions.md)."""

    batch_size: int = Field(30, ge=1, description="rollouts per iteration")
    elite_count: int = Field(10, ge=1, description="top rollouts of a batch that refit the task VAE (<= batch_size)")
    explore_prob: float = Field(0.2, ge=0, le=1, description="chance a correction comes from the exploration VAE")
    latent_dim: int = Field(4, ge=1, description="VAE latent size")
    kl_weight: float = Field(1.0, ge=0, description="weight of the KL term (1: the plain ELBO)")
    hidden: int = Field(32, ge=1, description="width of the encoder's and decoder's hidden layer")
    epochs: int = Field(30, ge=1, description="full-batch Adam steps per refit")
    lr: float = Field(0.01, gt=0, description="Adam's learning rate")
    init_std_m: float = Field(0.1, gt=0, description="per-coordinate std of the initial task VAE's corrections, m")
    min_std_m: float = Field(0.005, gt=0, description="floor of the VAEs' per-coordinate std, m")
    freeze_m: float = Field(
        0.025, gt=0, description="done when held at g+1 and the last row is under this object error, m"
    )
    rest_m: float = Field(
        0.015,
        ge=0,
        description="where the demonstrated object rests (within this of its first height), the done test also "
        "wants the rollout's object within this of the demonstration's height, m (0: no)",
    )

    @model_validator(mode="after")
    def _elites_fit_a_batch(self) -> WhirlParams:
        if self.elite_count > self.batch_size:
            raise ValueError(f"elite_count ({self.elite_count}) must be <= batch_size ({self.batch_size})")
        return self


class WhirlExplorer(Explorer):
    """The WHIRL baseline: a VAE policy over waypoint corrections, refitted on each batch's elites.

    Parameters: ``WhirlParams``.
    """

    Params: ClassVar[type[WhirlParams]] = WhirlParams
    params: WhirlParams

    def __init__(self, problem: ExplorationProblem, *, registry: Registry, seed: Seed, **params: Any) -> None:
        super().__init__(problem, registry=registry, seed=seed)
        p = self.params = WhirlParams.parse(self, params)
        self.batch_size, self.elite_count = p.batch_size, p.elite_count
        sub = problem.subtask
        ws = problem.workspace
        self._prior = ws.clip(np.asarray(sub.prior.hand.positions_m, dtype=np.float64))
        self._gripper = np.asarray(sub.prior.hand.gripper, dtype=np.float64).copy()
        self._n = self._prior.shape[0]
        self._held_row = int(sub.grasp_index) + 1
        self.dim = 3 * (self._n - 1)

        coin_seq, torch_seq = self.seed_sequence.spawn(2)
        self._rng = np.random.default_rng(coin_seq)
        self._gen = torch.Generator().manual_seed(int(torch_seq.generate_state(1, dtype=np.uint64)[0]))
        self.task_vae = CorrectionVAE.prior(
            self.dim, std_m=p.init_std_m, latent_dim=p.latent_dim, hidden=p.hidden, generator=self._gen
        )
        self.explore_vae: CorrectionVAE | None = None

        # history, one entry per told rollout
        self._corrections: list[np.ndarray] = []
        self._rewards: list[np.ndarray] = []
        self._returns: list[float] = []
        self._changes: list[float] = []
        self._sources: list[str] = []
        # the current batch: (correction (d,), source) per rollout, and the history row where it starts
        first = self.task_vae.sample(self.batch_size - 1, generator=self._gen)
        self._batch: list[tuple[np.ndarray, str]] = [(np.zeros(self.dim), "prior")]
        self._batch += [(c, "task") for c in first]
        self._batch_start = 0
        self._asked: tuple[np.ndarray, str] = (np.zeros(self.dim), "prior")
        self._solution: Plan | None = None
        self._elite_rows = np.zeros(0, dtype=np.int64)
        self._explore_rows = np.zeros(0, dtype=np.int64)
        self.refits = 0
        self.last_fit: dict[str, dict[str, float]] = {}

    # Explorer ---------------------------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self._solution is not None

    @property
    def phase(self) -> Phase:
        return "task"

    @property
    def solution(self) -> Plan | None:
        return self._solution

    def _ask(self) -> Plan:
        correction, source = self._batch[len(self._returns) - self._batch_start]
        pos = self._prior.copy()
        pos[1:] += correction.reshape(-1, 3)
        pos = self.problem.workspace.clip(pos)
        executed = (pos - self._prior)[1:].reshape(-1)  # what the robot is sent, after clipping
        plan = Plan(positions_m=pos, gripper=self._gripper, index=np.arange(self._n))
        self._asked = (executed, source)
        return plan

    def _tell(self, feedback: Feedback) -> None:
        correction, source = self._asked
        plan = feedback.plan
        rewards = np.asarray(feedback.rewards, dtype=np.float64)
        reference = rewards if not self._rewards else self._rewards[0]  # rollout 0 is the prior's replay
        self._corrections.append(correction)
        self._rewards.append(rewards)
        self._returns.append(float(np.sum(rewards)))
        self._changes.append(float(np.sum(np.abs(rewards - reference))))
        self._sources.append(source)
        p, track = self.params, self.problem.subtask.prior.obj.positions_m
        if feedback.solved_from(self._held_row, p.freeze_m, track_m=track, rest_m=p.rest_m):
            self._solution = plan
            return
        if len(self._returns) - self._batch_start == self.batch_size:
            self._refit()
            self._draw_batch()

    # the WHIRL iteration ----------------------------------------------------------------------------------------
    def _ranked(self, scores: np.ndarray) -> np.ndarray:
        """Row order by score, highest first, ties in a seeded random order."""
        ties = np.asarray(self._rng.random(scores.shape[0]))
        return np.lexsort(np.stack([ties, -scores])).astype(np.int64)  # the last key is the primary one

    def _refit(self) -> None:
        """Refit the task VAE on the finished batch's elites and the exploration VAE on the most changing rollouts."""
        batch = np.arange(self._batch_start, len(self._returns))
        returns = np.asarray(self._returns)[batch]
        self._elite_rows = batch[self._ranked(returns)[: self.elite_count]]
        self.last_fit["task"] = self._fit(self.task_vae, self._elite_rows)
        self._explore_rows = self._ranked(np.asarray(self._changes))[: self.elite_count]
        if self.explore_vae is None:
            self.explore_vae = CorrectionVAE(
                self.dim, latent_dim=self.params.latent_dim, hidden=self.params.hidden, generator=self._gen
            )
        self.last_fit["explore"] = self._fit(self.explore_vae, self._explore_rows)
        self.refits += 1

    def _fit(self, vae: CorrectionVAE, rows: np.ndarray) -> dict[str, float]:
        x = np.stack([self._corrections[int(i)] for i in rows])
        p = self.params
        return vae.fit(x, generator=self._gen, epochs=p.epochs, lr=p.lr, kl_weight=p.kl_weight, min_std_m=p.min_std_m)

    def _draw_batch(self) -> None:
        """The next batch's corrections: each from the exploration VAE with probability explore_prob."""
        assert self.explore_vae is not None
        explore = self._rng.random(self.batch_size) < self.params.explore_prob
        n_explore = int(np.count_nonzero(explore))
        from_explore = iter(self.explore_vae.sample(n_explore, generator=self._gen))
        from_task = iter(self.task_vae.sample(self.batch_size - n_explore, generator=self._gen))
        self._batch = [(next(from_explore), "explore") if e else (next(from_task), "task") for e in explore]
        self._batch_start = len(self._returns)

    # what happened so far ---------------------------------------------------------------------------------------
    @property
    def rollouts(self) -> int:
        """Rollouts told so far."""
        return len(self._returns)

    @property
    def corrections_m(self) -> np.ndarray:
        """(N, d) the executed corrections (after workspace clipping), one row per told rollout, metres."""
        return np.stack(self._corrections) if self._corrections else np.zeros((0, self.dim))

    @property
    def returns(self) -> np.ndarray:
        """(N,) each told rollout's return: the sum of its rows' rewards (the reward's unit)."""
        return np.asarray(self._returns, dtype=np.float64)

    @property
    def changes(self) -> np.ndarray:
        """(N,) each told rollout's scene change: sum over rows of |reward - prior replay's reward|."""
        return np.asarray(self._changes, dtype=np.float64)

    @property
    def sources(self) -> tuple[str, ...]:
        """Where each told rollout's correction came from: "prior", "task" or "explore"."""
        return tuple(self._sources)

    @property
    def elite_rows(self) -> np.ndarray:
        """(elite_count,) history rows the task VAE was last refitted on (empty before the first refit)."""
        return self._elite_rows.copy()

    @property
    def explore_rows(self) -> np.ndarray:
        """(elite_count,) history rows the exploration VAE was last refitted on (empty before the first refit)."""
        return self._explore_rows.copy()
