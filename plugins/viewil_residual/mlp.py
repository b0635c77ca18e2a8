"""The paper's residual network: an MLP that maps a prior waypoint to the correction eta it needed.

Architecture and training follow the paper (section 4.4 and the appendix "Residual network"): 3 -> hidden -> hidden
-> 3 with ReLU, MSE loss, Adam, 100 epochs, and a step decay of the learning rate by the factor 0.15. Inputs (prior
waypoints) and targets (solved - prior) are standardised per axis with statistics kept in the model.

The paper's initial learning rate, 0.1, is not the default (0.01; the measurement is in docs/decisions.md,
``residual.lr``); ``lr=0.1`` restores the paper's setting.

Schedule: the learning rate is multiplied by ``lr_decay`` every ``lr_decay_every`` epochs (at epoch 50 of 100 by
default, so the second half fine-tunes at 0.15 x the rate). Every ``fit`` starts from freshly initialised weights:
the paper retrains on all solved tasks so far, and refitting from the same seed and data gives the same model.

Randomness (weight initialisation, minibatch order) comes only from a ``torch.Generator`` seeded from ``seed``; the
global torch, numpy and thread settings are never touched. Same seed, data and thread count -> bit-identical weights.
"""

from __future__ import annotations

import errno
import io
import itertools
import math
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from pydantic import Field
from torch import nn

from view_core.arrays import as_array
from view_core.checks import Seed, seed_sequence
from view_core.errors import ModelFileError, NotFittedError, ShapeError
from view_core.interfaces import Residual
from view_core.params import Params

__all__ = ["MLPResidual", "MLPParams"]

_FORMAT = "viewil_residual.mlp"
_VERSION = 1
_DTYPE = torch.float64  # waypoints are metres with sub-millimetre detail; the network is tiny, so float64 is free
_STATS = ("x_mean", "x_std", "y_mean", "y_std")


class MLPParams(Params):
    """``MLPResidual``'s hyper-parameters (the paper's appendix, but lr; docs/decisions.md, ``residual.*``)."""

    hidden: int = Field(64, ge=1, description="width of both hidden layers")
    epochs: int = Field(100, ge=1, description="passes over the data")
    lr: float = Field(0.01, gt=0, description="Adam's initial learning rate (the paper: 0.1)")
    lr_decay: float = Field(0.15, gt=0, le=1, description="factor applied every lr_decay_every epochs")
    lr_decay_every: int = Field(50, ge=1, description="epochs between two learning-rate decays")
    batch_size: int = Field(16, ge=1, description="minibatch size")
    weight_decay: float = Field(0.0, ge=0, description="Adam's L2 penalty")


def _scale(std: np.ndarray) -> np.ndarray:
    """Per-axis scale for standardising; an axis without spread (e.g. one sample) is left unscaled."""
    return np.where(std > 1e-9, std, 1.0)


class MLPResidual(Residual):
    """Residual Phi(waypoint) = eta, trained on (prior, solved) waypoint pairs; the corrected prior is prior + eta.

    seed: int >= 0 or SeedSequence (weight initialisation and minibatch order). Parameters: ``MLPParams``.
    """

    Params: ClassVar[type[MLPParams]] = MLPParams

    def __init__(self, *, seed: Seed, **params: Any) -> None:
        self._seed = seed_sequence(seed, owner="MLPResidual")
        p = self.params = MLPParams.parse(self, params)
        self.hidden, self.epochs, self.lr, self.batch_size = p.hidden, p.epochs, p.lr, p.batch_size
        self.lr_decay, self.lr_decay_every, self.weight_decay = p.lr_decay, p.lr_decay_every, p.weight_decay
        self._net: nn.Sequential | None = None
        self._stats: dict[str, np.ndarray] = {}

    # construction ------------------------------------------------------------------------------------------------
    def hyperparameters(self) -> dict[str, Any]:
        return self.params.model_dump()

    def _build(self, generator: torch.Generator | None) -> nn.Sequential:
        """The network; with ``generator``, initialised as torch's nn.Linear would be, but from that generator."""
        sizes = [3, self.hidden, self.hidden, 3]
        layers: list[nn.Module] = []
        for k, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
            # skip_init: nn.Linear's own initialisation would draw from torch's global generator
            linear = nn.utils.skip_init(nn.Linear, fan_in, fan_out, dtype=_DTYPE)
            if generator is not None:
                nn.init.kaiming_uniform_(linear.weight, a=math.sqrt(5), generator=generator)
                bound = 1.0 / math.sqrt(fan_in)
                nn.init.uniform_(linear.bias, -bound, bound, generator=generator)
            layers.append(linear)
            if k < 2:
                layers.append(nn.ReLU())
        return nn.Sequential(*layers)

    @property
    def fitted(self) -> bool:
        return self._net is not None

    # training and prediction -------------------------------------------------------------------------------------
    def fit(self, priors_m: np.ndarray, solved_m: np.ndarray) -> dict[str, Any]:
        """Train from scratch on paired waypoints: priors_m, solved_m (N, 3) metres, N >= 1.

        Returns train_loss (last epoch's mean MSE, standardised units), train_rmse_m (RMS of the remaining
        correction error on the training pairs, metres), epochs and n_samples.
        """
        x = as_array("MLPResidual.fit.priors_m", priors_m, (None, 3))
        n = x.shape[0]
        if n == 0:
            raise ShapeError("MLPResidual.fit.priors_m: expected at least one waypoint pair, got 0")
        solved = as_array("MLPResidual.fit.solved_m", solved_m, (n, 3))
        y = solved - x
        stats = {
            "x_mean": x.mean(axis=0),
            "x_std": _scale(x.std(axis=0)),
            "y_mean": y.mean(axis=0),
            "y_std": _scale(y.std(axis=0)),
        }
        xt = torch.from_numpy((x - stats["x_mean"]) / stats["x_std"])
        yt = torch.from_numpy((y - stats["y_mean"]) / stats["y_std"])
        generator = torch.Generator().manual_seed(int(self._seed.generate_state(1, dtype=np.uint64)[0]))
        net = self._build(generator)
        opt = torch.optim.Adam(net.parameters(), lr=self.lr, weight_decay=self.weight_decay)
        schedule = torch.optim.lr_scheduler.StepLR(opt, step_size=self.lr_decay_every, gamma=self.lr_decay)
        loss_fn = nn.MSELoss()
        epoch_loss = math.nan
        net.train()
        for _ in range(self.epochs):
            order = torch.randperm(n, generator=generator)
            total = 0.0
            for start in range(0, n, self.batch_size):
                batch = order[start : start + self.batch_size]
                opt.zero_grad()
                loss = loss_fn(net(xt[batch]), yt[batch])
                loss.backward()
                opt.step()
                total += float(loss.detach()) * batch.shape[0]
            epoch_loss = total / n
            schedule.step()
        net.eval()
        self._net, self._stats = net, stats
        remaining = y - self.predict(x)
        return {
            "train_loss": epoch_loss,
            "train_rmse_m": float(np.sqrt(np.mean(np.sum(remaining**2, axis=1)))),
            "epochs": self.epochs,
            "n_samples": n,
        }

    def predict(self, waypoints_m: np.ndarray) -> np.ndarray:
        """waypoints_m: (N, 3) prior waypoints, metres -> eta: (N, 3) float64 metres, the correction to add."""
        if self._net is None:
            raise NotFittedError("MLPResidual.predict: the residual is not trained; call fit() or load() first")
        x = as_array("MLPResidual.predict.waypoints_m", waypoints_m, (None, 3))
        s = self._stats
        with torch.no_grad():
            out = self._net(torch.from_numpy((x - s["x_mean"]) / s["x_std"])).numpy()
        return out * s["y_std"] + s["y_mean"]

    # persistence -------------------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write weights, normalisation statistics, hyper-parameters and seed to one ``torch.save`` file.

        The bytes depend on the model alone: ``torch.save`` to a path names the archive's folder after the file,
        so the archive is built in memory (folder "archive") and then written, and the same model saved under
        another name (a campaign's temporary file, named by its process) has the same content digest.
        """
        if self._net is None:
            raise NotFittedError("MLPResidual.save: the residual is not trained; call fit() or load() first")
        entropy = self._seed.entropy
        payload = {
            "format": _FORMAT,
            "version": _VERSION,
            "hyperparameters": self.hyperparameters(),
            "seed": {
                "entropy": list(entropy) if isinstance(entropy, list | tuple) else entropy,
                "spawn_key": list(self._seed.spawn_key),
            },
            "stats": {k: torch.from_numpy(v.copy()) for k, v in self._stats.items()},
            "state_dict": self._net.state_dict(),
        }
        buffer = io.BytesIO()
        torch.save(payload, buffer)
        Path(path).write_bytes(buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> MLPResidual:
        """Read a model written by ``save``; only tensors and plain values are unpickled (``weights_only``)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(errno.ENOENT, "residual model file not found", str(path))
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises RuntimeError, UnpicklingError, EOFError, ... for a bad file
            raise ModelFileError(
                f"{path}: not a readable residual model file ({type(exc).__name__}: {exc})", path=path
            ) from exc
        try:
            return cls._from_payload(payload)
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise ModelFileError(f"{path}: not a valid {_FORMAT} model: {exc}", path=path) from exc

    @classmethod
    def _from_payload(cls, payload: Any) -> MLPResidual:
        if not isinstance(payload, dict) or payload.get("format") != _FORMAT:
            found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
            raise ShapeError(f"format: expected {_FORMAT!r}, got {found!r}")
        if payload.get("version") != _VERSION:
            raise ShapeError(f"version: expected {_VERSION}, got {payload.get('version')!r}")
        seed = payload["seed"]
        entropy = seed["entropy"]
        seq = np.random.SeedSequence(entropy, spawn_key=tuple(seed["spawn_key"]))
        model = cls(seed=seq, **payload["hyperparameters"])
        stats: dict[str, np.ndarray] = {}
        for key in _STATS:
            value = payload["stats"][key]
            if not isinstance(value, torch.Tensor) or tuple(value.shape) != (3,):
                raise ShapeError(f"stats.{key}: expected a (3,) tensor, got {value!r}")
            stats[key] = value.to(_DTYPE).numpy().copy()
        net = model._build(None)
        net.load_state_dict(payload["state_dict"], strict=True)  # checks names and shapes
        net.eval()
        model._net, model._stats = net, stats
        return model
