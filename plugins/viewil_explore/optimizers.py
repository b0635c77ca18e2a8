"""Black-box maximisers on a box, spoken to with ask/tell: Gaussian-process BO and uniform random search.

Both build on ``view_core.interfaces.Optimizer``, which owns the ask -> tell order, returns ``x0`` on the first
ask when one is given and clips every point into the bounds; these implement ``_ask`` and ``_tell``.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from bayes_opt import BayesianOptimization, acquisition
from pydantic import Field, field_validator, model_validator
from sklearn.gaussian_process.kernels import Matern

from view_core.checks import Seed, int_seed
from view_core.errors import ConfigError
from view_core.interfaces import Optimizer
from view_core.model import Box
from view_core.params import NoParams, Params

__all__ = ["BayesianOptimizer", "BOParams", "RandomSearch"]


class RandomSearch(Optimizer):
    """Uniform samples in the box (``x0`` first when given): the baseline every other optimizer must beat."""

    Params = NoParams

    def __init__(self, bounds: Box, *, seed: Seed, x0: np.ndarray | None = None) -> None:
        super().__init__(bounds, seed=seed, x0=x0)
        self._rng = np.random.default_rng(self._seq)

    def _ask(self) -> np.ndarray:
        return self._rng.uniform(self._bounds.lower, self._bounds.upper)


class _Budget:
    """Mixin fixing the acquisition optimiser's budget.

    ``BayesianOptimization.suggest()`` does not pass one on, and the library default (10,000 random warm-up points,
    then 10 L-BFGS-B runs with numerical gradients, plus 5 GP fit restarts) costs ~0.2 s of CPU per ask in 3-D and
    ~0.7 s in 9-D here: ~20x what a trial can afford.
    """

    n_warmup: int = 10_000
    n_lbfgs: int = 10

    def suggest(
        self,
        gp: Any,
        target_space: Any,
        n_random: int = 10_000,
        n_smart: int = 10,
        fit_gp: bool = True,
        random_state: Any = None,
    ) -> Any:
        """The library's suggest with this budget in place of ``n_random`` / ``n_smart``."""
        return super().suggest(  # type: ignore[misc]
            gp=gp,
            target_space=target_space,
            n_random=self.n_warmup,
            n_smart=self.n_lbfgs,
            fit_gp=fit_gp,
            random_state=random_state,
        )


class _UCB(_Budget, acquisition.UpperConfidenceBound):
    pass


class _EI(_Budget, acquisition.ExpectedImprovement):
    pass


class BOParams(Params):
    """``BayesianOptimizer``'s parameters (the reasons for each default: docs/decisions.md, ``bo.*``)."""

    acquisition: Literal["ucb", "ei"] = Field("ucb", description="upper confidence bound or expected improvement")
    kappa: float = Field(2.576, ge=0, description="UCB's exploration weight (the library's 99% bound)")
    xi: float = Field(0.01, ge=0, description="EI's improvement margin, normalised reward units")
    exploration_decay: float | None = Field(None, gt=0, le=1, description="factor on kappa / xi per suggestion")
    exploration_decay_delay: int | None = Field(None, ge=0, description="suggestions before the decay starts")
    nu: float = Field(2.5, allow_inf_nan=True, description="Matern smoothness: 0.5, 1.5, 2.5 or inf")
    n_initial: int = Field(2, ge=0, description="uniform points after x0 before the GP leads (>= 1 without x0)")
    length_scale: float = Field(0.3, gt=0, description="starting Matern length scale, unit-cube units")
    length_scale_min: float = Field(
        0.01, gt=0, le=10.0, description="shortest length scale the GP's fit may reach, unit-cube units"
    )
    n_warmup: int = Field(2000, ge=1, description="random candidates scored per acquisition optimisation")
    n_lbfgs: int = Field(0, ge=0, description="L-BFGS-B polishing runs per acquisition optimisation")
    gp_restarts: int = Field(0, ge=0, description="extra restarts of the GP's marginal-likelihood fit")
    noise: float = Field(
        1e-6, gt=0, description="variance added to the GP's diagonal, in units of the normalised values' variance"
    )

    @field_validator("nu")
    @classmethod
    def _known_nu(cls, nu: float) -> float:
        # other values work but make sklearn evaluate Bessel functions: ~10x slower per prediction
        if nu not in (0.5, 1.5, 2.5) and not (math.isinf(nu) and nu > 0):
            raise ValueError("expected 0.5, 1.5, 2.5 or inf")
        return nu

    @model_validator(mode="after")
    def _start_within_bounds(self) -> BOParams:
        if self.length_scale < self.length_scale_min:
            raise ValueError(
                f"length_scale ({self.length_scale}) must be >= length_scale_min ({self.length_scale_min})"
            )
        return self


class BayesianOptimizer(Optimizer):
    """Gaussian-process Bayesian optimisation (bayesian-optimization 3.x) on the box, maximising.

    The GP works in the unit cube of the box's non-degenerate axes (an axis of zero width is held at its value),
    so its length scale is relative to the box whatever the units; the library's GP settings are kept otherwise
    (normalize_y; ``noise``, 1e-6 by default, on the diagonal). Asks go: ``x0`` (when given), then ``n_initial``
    uniform points, then the argmax of the acquisition. A point told twice is registered once (the GP takes values
    as noise-free up to ``noise``, and a repeated point would only make it ill-conditioned). Same seed and same
    tells give the same asks.
    Parameters: ``BOParams``.
    """

    Params = BOParams

    def __init__(self, bounds: Box, *, seed: Seed, x0: np.ndarray | None = None, **params: Any) -> None:
        super().__init__(bounds, seed=seed, x0=x0)
        p = self.params = BOParams.parse(self, params)
        if p.n_initial < 1 and self._x0 is None:
            raise ConfigError("BayesianOptimizer.n_initial: expected >= 1 without x0, got 0", key="n_initial")
        decay, delay = p.exploration_decay, p.exploration_decay_delay
        acq: _Budget = (
            _UCB(kappa=p.kappa, exploration_decay=decay, exploration_decay_delay=delay)
            if p.acquisition == "ucb"
            else _EI(xi=p.xi, exploration_decay=decay, exploration_decay_delay=delay)
        )
        acq.n_warmup, acq.n_lbfgs = p.n_warmup, p.n_lbfgs
        self._n_initial = p.n_initial
        init_seq, bo_seq = self._seq.spawn(2)
        self._rng = np.random.default_rng(init_seq)
        width = bounds.upper - bounds.lower
        self._free = np.flatnonzero(width > 0)
        self._keys = [f"x{i:02d}" for i in range(self._free.size)]
        self._bo: BayesianOptimization | None = None
        if self._free.size:
            self._bo = BayesianOptimization(
                f=None,
                pbounds={k: (0.0, 1.0) for k in self._keys},
                acquisition_function=acq,  # type: ignore[arg-type]
                random_state=np.random.RandomState(int_seed(bo_seq)),
                verbose=0,
            )
            kernel = Matern(nu=p.nu, length_scale=p.length_scale, length_scale_bounds=(p.length_scale_min, 1e1))
            self._bo.set_gp_params(kernel=kernel, n_restarts_optimizer=p.gp_restarts, alpha=p.noise)

    def _to_unit(self, x: np.ndarray) -> np.ndarray:
        lo, hi = self._bounds.lower[self._free], self._bounds.upper[self._free]
        return np.clip((x[self._free] - lo) / (hi - lo), 0.0, 1.0)

    def _from_unit(self, u: np.ndarray) -> np.ndarray:
        x = self._bounds.lower.copy()
        lo, hi = self._bounds.lower[self._free], self._bounds.upper[self._free]
        x[self._free] = lo + np.clip(u, 0.0, 1.0) * (hi - lo)
        return x

    def _ask(self) -> np.ndarray:
        if self._bo is None:
            return self._bounds.lower.copy()
        n_random = self._n_initial + (1 if self._x0 is not None else 0)
        if self._n_told < n_random or len(self._bo.space) == 0:
            return self._from_unit(self._rng.uniform(0.0, 1.0, self._free.size))
        suggestion = self._bo.suggest()
        return self._from_unit(np.asarray(self._bo.space.params_to_array(suggestion), dtype=np.float64))

    def _tell(self, x: np.ndarray, value: float) -> None:
        if self._bo is None:
            return
        u = self._to_unit(x)
        if u in self._bo.space:
            return
        self._bo.register(params=self._bo.space.array_to_params(u), target=value)
