"""``check_residual``: the contract of ``view_core.interfaces.Residual`` on a smooth synthetic correction field.

Rules: ``construct`` (``factory(seed=0)``); ``predict.before_fit`` (NotFittedError); ``fit.stats`` (fit returns a
dict); ``predict.shape`` ((N, 3) in -> finite (N, 3) out, for N other than the training size and N = 1);
``save_load`` (a model saved into a temporary directory and read back by the class's ``load`` predicts the same,
to 1e-9 m); ``seed.sequence``; ``determinism.seed`` (same seed and data, the same predictions, bit for bit);
``input.unchanged`` (fit and predict leave their arrays as they were); and the ``params.*`` rules.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from view_core.errors import NotFittedError
from view_core.testing.common import check_params, class_name, construct
from view_core.testing.results import CheckReport, Rules, Violation, ensure, expect_raises

__all__ = ["check_residual"]

#: a loaded model may differ from the saved one by float formatting: a nanometre is nothing to a waypoint
_LOAD_TOL_M = 1e-9


def _data(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(24, 3) priors, (24, 3) solved waypoints (prior + a smooth field), (7, 3) query points; metres."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array([0.3, -0.3, 0.0]), np.array([0.7, 0.3, 0.4])
    priors = rng.uniform(lo, hi, (24, 3))
    eta = 0.05 * np.tanh(np.stack([priors[:, 1] * 4, priors[:, 0] * 3 - 1.5, priors[:, 2] * 2], axis=1))
    return priors, priors + eta, rng.uniform(lo, hi, (7, 3))


def _predict(model: Any, x: np.ndarray, what: str) -> np.ndarray:
    try:
        out = model.predict(x)
    except Exception as exc:
        raise Violation(f"{what}: predict raised {type(exc).__name__}: {exc}") from None
    ensure(isinstance(out, np.ndarray), f"{what}: predict returned a {type(out).__name__}, not an ndarray")
    ensure(out.shape == x.shape, f"{what}: predict of {x.shape} returned shape {out.shape}")
    ensure(bool(np.all(np.isfinite(out))), f"{what}: predict returned non-finite values")
    return np.array(out, dtype=np.float64, copy=True)


def _fit(model: Any, priors: np.ndarray, solved: np.ndarray) -> Any:
    try:
        return model.fit(priors, solved)
    except Exception as exc:
        raise Violation(f"fit raised {type(exc).__name__}: {exc}") from None


def check_residual(factory: Callable[..., Any], *, subject: str | None = None, seed: int = 0) -> CheckReport:
    """Check the residual ``factory(seed=...)`` builds (a class, or a callable taking the ``seed`` keyword).

    ``load`` is called on the built model's class (it is a classmethod of the interface).
    """
    rules = Rules(subject or class_name(factory), "residuals")
    model = construct(rules, factory, seed=seed)
    if model is None:
        return rules.report()
    check_params(rules, type(model), "residuals", seed=seed)
    priors, solved, query = _data(seed)
    rules.check(
        "predict.before_fit",
        lambda: expect_raises((NotFittedError,), lambda: model.predict(query.copy()), "predict() before fit()"),
    )

    def stats() -> None:
        out = _fit(model, priors.copy(), solved.copy())
        ensure(isinstance(out, dict), f"fit returned a {type(out).__name__}, expected a dict of training statistics")

    fitted = rules.check("fit.stats", stats)

    def shapes() -> None:
        _predict(model, query.copy(), "7 query points")
        _predict(model, query[:1].copy(), "1 query point")
        _predict(model, priors.copy(), "the training points")

    rules.check("predict.shape", shapes)

    def save_load() -> None:
        before = _predict(model, query.copy(), "before save")
        with tempfile.TemporaryDirectory(prefix="viewil-check-") as tmp:
            path = Path(tmp) / "model"
            model.save(path)
            loaded = type(model).load(path)
        after = _predict(loaded, query.copy(), "the loaded model")
        gap = float(np.max(np.abs(after - before)))
        ensure(gap <= _LOAD_TOL_M, f"the loaded model's predictions differ by up to {gap:.3g} m")

    if fitted:
        rules.check("save_load", save_load)
    else:
        rules.skip("save_load", "not checked: fit.stats failed")

    def seed_sequence() -> None:
        fresh = factory(seed=np.random.SeedSequence(seed))
        _fit(fresh, priors.copy(), solved.copy())
        _predict(fresh, query.copy(), "a model seeded with a SeedSequence")

    rules.check("seed.sequence", seed_sequence)

    def determinism() -> None:
        runs = []
        for _ in range(2):
            fresh = factory(seed=seed + 3)
            _fit(fresh, priors.copy(), solved.copy())
            runs.append(_predict(fresh, query.copy(), f"seed {seed + 3}"))
        gap = float(np.max(np.abs(runs[0] - runs[1])))
        ensure(np.array_equal(runs[0], runs[1]), f"same seed and data, predictions differ by up to {gap:.3g} m")

    rules.check("determinism.seed", determinism)

    def unchanged() -> None:
        p, s, q = priors.copy(), solved.copy(), query.copy()
        fresh = factory(seed=seed)
        _fit(fresh, p, s)
        ensure(np.array_equal(p, priors) and np.array_equal(s, solved), "fit changed its input arrays")
        _predict(fresh, q, "after fit")
        ensure(np.array_equal(q, query), "predict changed its input array")

    rules.check("input.unchanged", unchanged)
    return rules.report()
