"""WHIRL (Bahl et al., RSS 2022) as the VIEW paper re-implemented it (appendix "Challenges with WHIRL").

WHIRL has no public code; this follows the VIEW paper's description of its re-implementation. The policy is a VAE
(four linear layers, trained with a reconstruction and a KL term, ``viewil_whirl.vae``) over *corrections* to the
prior's waypoints: every row after the start, flattened, d = 3 (n - 1) metres. WHIRL's own reward (inpainted
video embeddings) is replaced, as in the paper, by VIEW's object reward (``Feedback.rewards``).

One iteration is one batch of ``batch_size`` rollouts, executed one per ask:

1. each correction of the batch comes from the task-policy VAE, or with probability ``explore_prob`` from the
   exploration VAE (z ~ N(0, I), decoded, plus the decoder's learned noise); the batch is drawn when the previous
   one finishes, so an ask only builds a plan;
2. when the batch's last rollout is told, its rollouts are ranked by their return (the sum of the plan rows'
   rewards) and the task VAE is refitted on the top ``elite_count``;
3. the exploration VAE is refitted on the ``elite_count`` rollouts so far that changed the scene most: the largest
   summed |r_i - r_prior| over rows, where r_prior are the rewards of the prior's own replay (a missed grasp leaves
   the object in place and changes nothing; a knock or a grasp that carries the object does).

The first batch starts with the prior itself (correction 0: its rewards are the reference for the scene change)
and draws the rest from the initial task VAE, which samples exactly N(0, init_std_m^2 I) (its decoder outputs zero
and its noise scale is init_std_m: see ``CorrectionVAE.prior``); the exploration VAE exists from the first refit
on, so the first batch has no exploration draws. Ties in a ranking are broken at random (seeded), so a plateau of
equal rewards, e.g. a batch where nothing was grasped, does not always elect the earliest rollouts (the prior).

There is no grasp/task split: every plan covers the whole subtask, and ``phase`` is always "task". Done when one
rollout holds the object at row g+1 and has every row from g+1 on under ``freeze_m`` object error, the test the
split explorers and the unified-BO baseline use, so the comparison is about the search, not the criterion (rows
before the grasp see the object standing still, where the error is only the demonstration estimate's, 1-2 cm, which
no correction can change). The learn loop caps the rollouts at its budget (100 in the paper).
"""

from __future__ import annotations

import numpy as np
import torch

from view_core.checks import check_int, check_real, seed_sequence
from view_core.errors import AskTellOrderError, ShapeError, SpecError
from view_core.interfaces import ExplorationProblem, Explorer, Seed
from view_core.model import Feedback, Plan
from view_core.registry import Registry
from viewil_whirl.vae import CorrectionVAE

__all__ = ["WhirlExplorer"]

#: plan positions that match to this (metres) are the same plan, so a plan that travelled as JSON still matches
_SAME_PLAN_ATOL_M = 1e-9


class WhirlExplorer(Explorer):
    """The WHIRL baseline: a VAE policy over waypoint corrections, refitted on each batch's elites.

    Parameters (defaults and why):
      batch_size=30: rollouts per iteration, WHIRL's ~30; within the learn budget of 100 that is three refits.
      elite_count=10: the top third of a batch refits the task VAE (WHIRL's ~10); also how many of the most
        scene-changing rollouts fit the exploration VAE.
      explore_prob=0.2: the chance that a correction comes from the exploration VAE: "mostly" the task policy,
        campaigns/whirl.toml's value.
      latent_dim=4: WHIRL's latent size.
      kl_weight=1.0: the weight of the KL term: 1 is the plain ELBO (the paper states a KL term, not a weight).
      hidden=32: width of the encoder's and the decoder's hidden layer; ten training points of d = 6-15
        coordinates need no more, and a refit stays a few milliseconds.
      epochs=30, lr=0.01: full-batch Adam steps per refit and their rate. Fitted on ten elites (d = 6-15), the
        model's samples match the elites' mean to ~0.04 of their std and their std to ~1%; more steps start to
        shrink the spread below the elites' (0.85x at 150 steps) and cost proportionally more. Each refit of both
        VAEs is 60 small steps, the one cost of the explorer that is not microseconds.
      init_std_m=0.1: per-coordinate std of the initial task VAE's corrections. The campaign prior is off by
        0.15 m per axis; 0.1 m reaches that in 1.5 std without sending most samples to the workspace walls.
      min_std_m=0.005: floor of the VAEs' per-coordinate std (decoder noise and standardisation), metres: ten
        elites that agree must not freeze the search; 5 mm per coordinate is ~9 mm per waypoint, well inside
        freeze_m.
      freeze_m=0.025: the object-error threshold of the done test, the VIEW explorer's task freeze (success is
        judged at 4 cm), so the two stop on the same criterion.
    """

    def __init__(
        self,
        problem: ExplorationProblem,
        *,
        registry: Registry,
        seed: Seed,
        batch_size: int = 30,
        elite_count: int = 10,
        explore_prob: float = 0.2,
        latent_dim: int = 4,
        kl_weight: float = 1.0,
        hidden: int = 32,
        epochs: int = 30,
        lr: float = 0.01,
        init_std_m: float = 0.1,
        min_std_m: float = 0.005,
        freeze_m: float = 0.025,
    ) -> None:
        owner = type(self).__name__
        if not isinstance(problem, ExplorationProblem):
            raise SpecError(f"{owner}.problem: expected an ExplorationProblem, got {type(problem).__name__}")
        self.problem = problem
        self._registry = registry
        self.batch_size = check_int(owner, "batch_size", batch_size, low=1)
        self.elite_count = check_int(owner, "elite_count", elite_count, low=1, high=self.batch_size)
        self.explore_prob = check_real(owner, "explore_prob", explore_prob, low=0.0, high=1.0)
        self.latent_dim = check_int(owner, "latent_dim", latent_dim, low=1)
        self.kl_weight = check_real(owner, "kl_weight", kl_weight, low=0.0)
        self.hidden = check_int(owner, "hidden", hidden, low=1)
        self.epochs = check_int(owner, "epochs", epochs, low=1)
        self.lr = check_real(owner, "lr", lr, low=0.0, strict=True)
        self.init_std_m = check_real(owner, "init_std_m", init_std_m, low=0.0, strict=True)
        self.min_std_m = check_real(owner, "min_std_m", min_std_m, low=0.0, strict=True)
        self.freeze_m = check_real(owner, "freeze_m", freeze_m, low=0.0, strict=True)

        sub = problem.subtask
        ws = problem.workspace
        self._prior = ws.clip(np.asarray(sub.prior.hand.positions_m, dtype=np.float64))
        self._gripper = np.asarray(sub.prior.hand.gripper, dtype=np.float64).copy()
        self._n = self._prior.shape[0]
        self._held_row = int(sub.grasp_index) + 1
        self.dim = 3 * (self._n - 1)

        coin_seq, torch_seq = seed_sequence(seed, owner=owner).spawn(2)
        self._rng = np.random.default_rng(coin_seq)
        self._gen = torch.Generator().manual_seed(int(torch_seq.generate_state(1, dtype=np.uint64)[0]))
        self.task_vae = CorrectionVAE.prior(
            self.dim, std_m=self.init_std_m, latent_dim=self.latent_dim, hidden=self.hidden, generator=self._gen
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
        self._pending: tuple[Plan, np.ndarray, str] | None = None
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
    def phase(self) -> str:
        return "task"

    @property
    def solution(self) -> Plan | None:
        return self._solution

    def ask(self) -> Plan:
        owner = type(self).__name__
        if self._pending is not None:
            raise AskTellOrderError(
                f"{owner}: ask() was called twice without tell(); tell() the result of the pending ask first"
            )
        if self.done:
            raise AskTellOrderError(f"{owner}: ask() after the subtask was solved; read .solution")
        correction, source = self._batch[len(self._returns) - self._batch_start]
        pos = self._prior.copy()
        pos[1:] += correction.reshape(-1, 3)
        pos = self.problem.workspace.clip(pos)
        executed = (pos - self._prior)[1:].reshape(-1)  # what the robot is sent, after clipping
        plan = Plan(positions_m=pos, gripper=self._gripper, index=np.arange(self._n))
        self._pending = (plan, executed, source)
        return plan

    def tell(self, feedback: Feedback) -> None:
        owner = type(self).__name__
        if self._pending is None:
            raise AskTellOrderError(f"{owner}: tell() was called without calling ask()")
        if not isinstance(feedback, Feedback):
            raise ShapeError(f"{owner}.tell: expected a Feedback, got {type(feedback).__name__}")
        plan, correction, source = self._pending
        if not _same_plan(plan, feedback.plan):
            raise AskTellOrderError(
                f"{owner}: tell() got a plan other than the one the pending ask() returned: "
                f"expected {plan.positions_m.tolist()}, got {feedback.plan.positions_m.tolist()}"
            )
        self._pending = None
        rewards = np.asarray(feedback.rewards, dtype=np.float64)
        reference = rewards if not self._rewards else self._rewards[0]  # rollout 0 is the prior's replay
        self._corrections.append(correction)
        self._rewards.append(rewards)
        self._returns.append(float(np.sum(rewards)))
        self._changes.append(float(np.sum(np.abs(rewards - reference))))
        self._sources.append(source)
        k = self._held_row
        held = bool(feedback.holding[k]) and not feedback.object_lost
        if held and bool(np.all(feedback.object_error_m[k:] < self.freeze_m)):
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
                self.dim, latent_dim=self.latent_dim, hidden=self.hidden, generator=self._gen
            )
        self.last_fit["explore"] = self._fit(self.explore_vae, self._explore_rows)
        self.refits += 1

    def _fit(self, vae: CorrectionVAE, rows: np.ndarray) -> dict[str, float]:
        x = np.stack([self._corrections[int(i)] for i in rows])
        return vae.fit(
            x, generator=self._gen, epochs=self.epochs, lr=self.lr, kl_weight=self.kl_weight, min_std_m=self.min_std_m
        )

    def _draw_batch(self) -> None:
        """The next batch's corrections: each from the exploration VAE with probability explore_prob."""
        assert self.explore_vae is not None
        explore = self._rng.random(self.batch_size) < self.explore_prob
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


def _same_plan(a: Plan, b: Plan) -> bool:
    return (
        len(a) == len(b)
        and np.array_equal(a.index, b.index)
        and np.array_equal(a.gripper, b.gripper)
        and bool(np.allclose(a.positions_m, b.positions_m, rtol=0.0, atol=_SAME_PLAN_ATOL_M))
    )
