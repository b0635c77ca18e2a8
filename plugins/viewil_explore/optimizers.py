"""Black-box maximisers on a box, spoken to with ask/tell: Gaussian-process BO and uniform random search.

Both return ``x0`` on the first ask when one is given (the prior's own point is tried first) and keep to the strict
ask -> tell order of ``view_core.interfaces.Optimizer``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from bayes_opt import BayesianOptimization, acquisition
from sklearn.gaussian_process.kernels import Matern

from view_core.arrays import as_array
from view_core.errors import ShapeError, SpecError
from view_core.interfaces import Optimizer, Seed
from view_core.model import Box
from viewil_explore._common import OrderGuard, check_int, check_real, int_seed, seed_sequence

__all__ = ["BayesianOptimizer", "RandomSearch"]


def _check_x0(owner: str, bounds: Box, x0: Any) -> np.ndarray | None:
    if x0 is None:
        return None
    x = as_array(f"{owner}.x0", x0, (bounds.dim,))
    if not bool(bounds.contains(x, tol=1e-9)):
        raise ShapeError(
            f"{owner}.x0: {x.tolist()} lies outside the bounds [{bounds.lower.tolist()}, {bounds.upper.tolist()}]"
        )
    return bounds.clip(x)


class _AskTellBase(Optimizer):
    """Order guard, x0 handling and the best point so far, shared by both optimizers."""

    def __init__(self, bounds: Box, *, seed: Seed, x0: np.ndarray | None) -> None:
        if not isinstance(bounds, Box):
            raise SpecError(f"{type(self).__name__}.bounds: expected a view_core Box, got {type(bounds).__name__}")
        self._bounds = bounds
        self._seq = seed_sequence(seed)
        self._x0 = _check_x0(type(self).__name__, bounds, x0)
        self._guard = OrderGuard(type(self).__name__)
        self._n_told = 0
        self._best: tuple[np.ndarray, float] | None = None

    @property
    def bounds(self) -> Box:
        return self._bounds

    @property
    def best(self) -> tuple[np.ndarray, float] | None:
        """(x, value) of the best point told so far, or None before the first tell."""
        return self._best

    def _next(self) -> np.ndarray:
        raise NotImplementedError

    def _record(self, x: np.ndarray, value: float) -> None:
        """Hook for subclasses: learn from a told point."""

    def ask(self) -> np.ndarray:
        self._guard.check_ask()
        x = self._x0 if (self._x0 is not None and self._n_told == 0) else self._next()
        x = np.array(self._bounds.clip(x), dtype=np.float64)
        self._guard.asked(x)
        return x.copy()

    def tell(self, x: np.ndarray, value: float) -> None:
        pending = self._guard.check_tell()
        x = np.asarray(x, dtype=np.float64)
        if x.shape != pending.shape or not np.allclose(x, pending, rtol=0.0, atol=1e-9):
            raise self._guard.mismatch("point", pending.tolist(), x.tolist())
        v = float(value)
        if not np.isfinite(v):
            raise ShapeError(f"{type(self).__name__}.tell: value must be finite, got {value!r}")
        self._guard.told()
        self._n_told += 1
        if self._best is None or v > self._best[1]:
            self._best = (pending.copy(), v)
        self._record(pending, v)


class RandomSearch(_AskTellBase):
    """Uniform samples in the box (``x0`` first when given): the baseline every other optimizer must beat."""

    def __init__(self, bounds: Box, *, seed: Seed, x0: np.ndarray | None = None) -> None:
        super().__init__(bounds, seed=seed, x0=x0)
        self._rng = np.random.default_rng(self._seq)

    def _next(self) -> np.ndarray:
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


class BayesianOptimizer(_AskTellBase):
    """Gaussian-process Bayesian optimisation (bayesian-optimization 3.x) on the box, maximising.

    The GP works in the unit cube of the box's non-degenerate axes (an axis of zero width is held at its value),
    so its length scale is relative to the box whatever the units; the library's GP settings are kept otherwise
    (alpha 1e-6, normalize_y). Asks go: ``x0`` (when given), then ``n_initial`` uniform points, then the argmax
    of the acquisition. A point told twice is registered once (the GP takes values as noise-free up to alpha, and a
    repeated point would only make it ill-conditioned). Same seed and same tells give the same asks.

    Parameters (defaults and why):
      acquisition="ucb": upper confidence bound mu + kappa * sigma ("ei": expected improvement with ``xi``);
        UCB needs no incumbent, which suits the sparse grasp rewards where most values are equal.
      kappa=2.576: the library's default (a 99% bound): explores enough in a small local box.
      xi=0.01: EI's improvement margin in normalised reward units (library default).
      exploration_decay=None, exploration_decay_delay=None: optional decay of kappa / xi per suggestion.
      nu=2.5: the Matern smoothness (library default); 1.5 for rougher rewards.
      n_initial=2: uniform points after x0 before the GP leads: with x0 that is 3 points, enough to fit a
        length scale in 3-D, and cheap compared with the ~15 rollouts a trial has.
      length_scale=0.3: the Matern kernel's starting length scale in the unit cube, fitted within [0.01, 10]
        (shorter than 1% of the box or longer than 10 boxes says nothing). Starting from the library's 1.0, a
        single marginal-likelihood fit often stayed too smooth (a Gaussian bump of sd 1/6 box: median best
        0.45 vs 0.97 of 1.0 after 20 asks, 8 seeds).
      n_warmup=2000, n_lbfgs=0: the acquisition optimiser's budget: 2000 random candidates scored in one
        vectorised GP prediction, and no L-BFGS-B polish (each run needs ~20 numerically differentiated
        predictions, ~20 ms). In 3-D the polish did no better overall on cone and bump test functions (10 seeds).
        One ask+tell costs 8-13 ms of CPU in 3-D with 5-60 points and 13-28 ms in 9-D with 30-100 points on this
        2-core machine (with the library's budget: 200-280 ms and ~730 ms).
      gp_restarts=0: extra random restarts of the GP's marginal-likelihood fit (library: 5); with the starting
        length scale above one fit sufficed on the test functions, and each restart costs as much as the fit.
    """

    def __init__(
        self,
        bounds: Box,
        *,
        seed: Seed,
        x0: np.ndarray | None = None,
        acquisition: str = "ucb",
        kappa: float = 2.576,
        xi: float = 0.01,
        exploration_decay: float | None = None,
        exploration_decay_delay: int | None = None,
        nu: float = 2.5,
        n_initial: int = 2,
        length_scale: float = 0.3,
        n_warmup: int = 2000,
        n_lbfgs: int = 0,
        gp_restarts: int = 0,
    ) -> None:
        super().__init__(bounds, seed=seed, x0=x0)
        owner = "BayesianOptimizer"
        if acquisition == "ucb":
            acq: _Budget = _UCB(
                kappa=check_real(owner, "kappa", kappa, low=0.0),
                exploration_decay=exploration_decay,
                exploration_decay_delay=exploration_decay_delay,
            )
        elif acquisition == "ei":
            acq = _EI(
                xi=check_real(owner, "xi", xi, low=0.0),
                exploration_decay=exploration_decay,
                exploration_decay_delay=exploration_decay_delay,
            )
        else:
            raise SpecError(f"{owner}.acquisition: expected 'ucb' or 'ei', got {acquisition!r}", key="acquisition")
        if nu not in (0.5, 1.5, 2.5, np.inf):
            # other values work but make sklearn evaluate Bessel functions: ~10x slower per prediction
            raise SpecError(f"{owner}.nu: expected 0.5, 1.5, 2.5 or inf, got {nu!r}", key="nu")
        self._n_initial = check_int(owner, "n_initial", n_initial, low=0 if self._x0 is not None else 1)
        acq.n_warmup = check_int(owner, "n_warmup", n_warmup, low=1)
        acq.n_lbfgs = check_int(owner, "n_lbfgs", n_lbfgs, low=0)
        gp_restarts = check_int(owner, "gp_restarts", gp_restarts, low=0)
        length_scale = check_real(owner, "length_scale", length_scale, low=0.0, strict=True)
        self.params = {
            "acquisition": acquisition,
            "kappa": kappa,
            "xi": xi,
            "nu": nu,
            "length_scale": length_scale,
            "n_initial": self._n_initial,
            "n_warmup": acq.n_warmup,
            "n_lbfgs": acq.n_lbfgs,
            "gp_restarts": gp_restarts,
        }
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
            kernel = Matern(nu=nu, length_scale=length_scale, length_scale_bounds=(1e-2, 1e1))
            self._bo.set_gp_params(kernel=kernel, n_restarts_optimizer=gp_restarts)

    def _to_unit(self, x: np.ndarray) -> np.ndarray:
        lo, hi = self._bounds.lower[self._free], self._bounds.upper[self._free]
        return np.clip((x[self._free] - lo) / (hi - lo), 0.0, 1.0)

    def _from_unit(self, u: np.ndarray) -> np.ndarray:
        x = self._bounds.lower.copy()
        lo, hi = self._bounds.lower[self._free], self._bounds.upper[self._free]
        x[self._free] = lo + np.clip(u, 0.0, 1.0) * (hi - lo)
        return x

    def _next(self) -> np.ndarray:
        if self._bo is None:
            return self._bounds.lower.copy()
        n_random = self._n_initial + (1 if self._x0 is not None else 0)
        if self._n_told < n_random or len(self._bo.space) == 0:
            return self._from_unit(self._rng.uniform(0.0, 1.0, self._free.size))
        suggestion = self._bo.suggest()
        return self._from_unit(np.asarray(self._bo.space.params_to_array(suggestion), dtype=np.float64))

    def _record(self, x: np.ndarray, value: float) -> None:
        if self._bo is None:
            return
        u = self._to_unit(x)
        if u in self._bo.space:
            return
        self._bo.register(params=self._bo.space.array_to_params(u), target=value)
