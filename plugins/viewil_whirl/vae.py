"""The VAE WHIRL's policies are made of: a generative model of corrections to the prior's waypoints.

Architecture: four linear layers, ``d -> hidden -> 2 * latent`` (encoder: mean and log-variance of q(z | x)) and
``latent -> hidden -> d`` (decoder: the mean of p(x | z)), ReLU between the two layers of each half, and one
learned standard deviation per coordinate for p(x | z) = N(decoder(z), sigma^2). The loss is the negative ELBO with
a weight on the KL term: Gaussian reconstruction NLL + kl_weight * KL(q(z | x) || N(0, I)).

Samples are ``decoder(z) + sigma * eps`` with z, eps ~ N(0, I): fitted to WHIRL's ~10 elites, a deterministic decoder
would collapse towards their mean and stop exploring, while the learned sigma keeps the elites' spread, so the search
narrows where they agree and stays wide where they do not (docs/decisions.md#vae.learned_sigma).

Data are standardised per coordinate by the training set's mean and std, the std floored at ``min_std_m`` (a
coordinate on which every elite agrees must not divide by zero), and sigma is floored at ``min_std_m`` in metres, so
agreeing elites narrow the search to that floor, never to nothing (docs/decisions.md#whirl.min_std_m).

Before its first fit a model is a *prior* (``CorrectionVAE.prior``): decoder output zero, sigma = 1 on the scale
``std_m``, so its samples are exactly N(0, std_m^2 I) (docs/decisions.md#vae.prior_model).

Randomness (weight initialisation, reparameterisation noise, samples) comes only from the ``torch.Generator``
passed in; torch's global state and thread settings are never touched. Every fit starts from fresh weights.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from view_core.arrays import as_array
from view_core.errors import ShapeError

__all__ = ["CorrectionVAE"]

_DTYPE = torch.float64  # mm detail in metres; the network is tiny, so float64 is free (docs/decisions.md#vae.float64)
_LOGVAR_RANGE = (-12.0, 6.0)  # q(z | x) log-variance clamp, keeps exp() finite (docs/decisions.md#vae.logvar_clamp)


def _linear(fan_in: int, fan_out: int, generator: torch.Generator) -> nn.Linear:
    """nn.Linear initialised as torch initialises it, but from ``generator`` (never the global generator)."""
    layer = nn.utils.skip_init(nn.Linear, fan_in, fan_out, dtype=_DTYPE)
    nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5), generator=generator)
    bound = 1.0 / math.sqrt(fan_in)
    nn.init.uniform_(layer.bias, -bound, bound, generator=generator)
    return layer


class CorrectionVAE(nn.Module):
    """A VAE over flattened corrections x: (d,) metres (d = 3 per corrected waypoint).

    Build with ``CorrectionVAE.prior`` (samples N(0, std_m^2 I)) and train with ``fit``; ``sample`` draws new
    corrections. ``centre_m``, ``scale_m``: (d,) the standardisation, metres.
    """

    def __init__(self, dim: int, *, latent_dim: int, hidden: int, generator: torch.Generator) -> None:
        super().__init__()
        if dim < 1 or latent_dim < 1 or hidden < 1:
            raise ShapeError(
                f"CorrectionVAE: dim, latent_dim and hidden must be >= 1, got {dim}, {latent_dim}, {hidden}"
            )
        self.dim, self.latent_dim, self.hidden = dim, latent_dim, hidden
        self.enc_hidden = _linear(dim, hidden, generator)
        self.enc_out = _linear(hidden, 2 * latent_dim, generator)
        self.dec_hidden = _linear(latent_dim, hidden, generator)
        self.dec_out = _linear(hidden, dim, generator)
        self.log_sigma = nn.Parameter(torch.zeros(dim, dtype=_DTYPE))
        self._set_scale(np.zeros(dim), np.ones(dim), 0.0)

    @classmethod
    def prior(
        cls, dim: int, *, std_m: float, latent_dim: int, hidden: int, generator: torch.Generator
    ) -> CorrectionVAE:
        """An unfitted model whose samples are exactly N(0, std_m^2 I): decoder output zero, sigma 1 on scale std_m."""
        if not std_m > 0:
            raise ShapeError(f"CorrectionVAE.prior: std_m must be > 0, got {std_m}")
        model = cls(dim, latent_dim=latent_dim, hidden=hidden, generator=generator)
        with torch.no_grad():
            model.dec_out.weight.zero_()
            model.dec_out.bias.zero_()
        model._set_scale(np.zeros(dim), np.full(dim, float(std_m)), 0.0)
        return model

    # the network ------------------------------------------------------------------------------------------------
    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x: (N, d) standardised -> mean, log-variance of q(z | x), each (N, latent_dim)."""
        h = self.enc_out(torch.relu(self.enc_hidden(x)))
        mu, logvar = h[:, : self.latent_dim], h[:, self.latent_dim :]
        return mu, logvar.clamp(*_LOGVAR_RANGE)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """z: (N, latent_dim) -> the mean of p(x | z): (N, d) standardised."""
        return self.dec_out(torch.relu(self.dec_hidden(z)))

    def _set_scale(self, centre_m: np.ndarray, scale_m: np.ndarray, min_std_m: float) -> None:
        """Standardisation (d,) metres, and the floor of log sigma that keeps sigma >= min_std_m in metres."""
        self.centre_m, self.scale_m, self.min_std_m = centre_m, scale_m, float(min_std_m)
        floor = np.minimum(self.min_std_m / scale_m, 1.0)
        self._log_floor = torch.from_numpy(np.log(np.maximum(floor, 1e-300)))

    def _log_sigma(self) -> torch.Tensor:
        """(d,) log of the decoder's std, standardised units, floored (min_std_m in metres)."""
        return torch.maximum(self.log_sigma, self._log_floor)

    @property
    def sigma_m(self) -> np.ndarray:
        """(d,) the decoder's std in metres."""
        with torch.no_grad():
            return np.exp(self._log_sigma().numpy()) * self.scale_m

    # training and sampling --------------------------------------------------------------------------------------
    def fit(
        self,
        x_m: np.ndarray,
        *,
        generator: torch.Generator,
        epochs: int,
        lr: float,
        kl_weight: float,
        min_std_m: float,
    ) -> dict[str, float]:
        """Train from fresh weights on corrections x_m: (N, d) metres, N >= 1, full-batch Adam for ``epochs`` steps.

        Returns loss, reconstruction and kl (last epoch, mean per sample, standardised units) and n_samples.
        """
        x = as_array("CorrectionVAE.fit.x_m", x_m, (None, self.dim))
        if x.shape[0] == 0:
            raise ShapeError("CorrectionVAE.fit.x_m: expected at least one correction, got 0")
        if not min_std_m > 0:
            raise ShapeError(f"CorrectionVAE.fit.min_std_m: expected > 0, got {min_std_m}")
        fresh = CorrectionVAE(self.dim, latent_dim=self.latent_dim, hidden=self.hidden, generator=generator)
        self.load_state_dict(fresh.state_dict())
        self._set_scale(x.mean(axis=0), np.maximum(x.std(axis=0), min_std_m), min_std_m)
        xt = torch.from_numpy((x - self.centre_m) / self.scale_m)
        # one draw for every step's reparameterisation noise, and foreach Adam: the network is so small that dispatch,
        # not arithmetic, is the cost (docs/decisions.md#vae.fit_loop)
        eps = torch.randn((epochs, x.shape[0], self.latent_dim), generator=generator, dtype=_DTYPE)
        opt = torch.optim.Adam(self.parameters(), lr=lr, foreach=True)
        rec = kl = loss = torch.zeros((), dtype=_DTYPE)
        for step in range(epochs):
            opt.zero_grad()
            mu, logvar = self.encode(xt)
            z = mu + torch.exp(0.5 * logvar) * eps[step]
            log_sigma = self._log_sigma()
            rec = (0.5 * ((xt - self.decode(z)) * torch.exp(-log_sigma)) ** 2 + log_sigma).sum(dim=1).mean()
            kl = (-0.5 * (1.0 + logvar - mu**2 - torch.exp(logvar))).sum(dim=1).mean()
            loss = rec + kl_weight * kl
            loss.backward()
            opt.step()
        return {
            "loss": float(loss.detach()),
            "reconstruction": float(rec.detach()),
            "kl": float(kl.detach()),
            "n_samples": float(x.shape[0]),
        }

    def sample(self, count: int, *, generator: torch.Generator) -> np.ndarray:
        """(count, d) corrections, metres: decoder(z) + sigma * eps with z, eps ~ N(0, I), un-standardised."""
        if count < 0:
            raise ShapeError(f"CorrectionVAE.sample.count: expected >= 0, got {count}")
        with torch.no_grad():
            z = torch.randn((count, self.latent_dim), generator=generator, dtype=_DTYPE)
            eps = torch.randn((count, self.dim), generator=generator, dtype=_DTYPE)
            x = self.decode(z) + torch.exp(self._log_sigma()) * eps
        return x.numpy() * self.scale_m + self.centre_m
