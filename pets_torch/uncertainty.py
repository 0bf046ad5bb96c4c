"""Aleatoric and epistemic uncertainty of K predicted Gaussians (DESIGN.md section 6).

The epistemic measure is the generalised Jensen-Shannon divergence of the K diagonal Gaussians
``p_k = N(mu_k, var_k)`` with equal weights, ``JSD = H(mean_k p_k) - mean_k H(p_k)``. The mixture
entropy has no closed form; Kolchinsky & Tracey (2017, "Estimating mixture entropy with pairwise
distances") bound it with a pairwise distance D:
``H_D = mean_i H(p_i) - mean_i log mean_j exp(-D(p_i, p_j))``, so
``JSD_D = -mean_i log mean_j exp(-D(p_i, p_j))``. D = Bhattacharyya gives a lower bound, D = KL an
upper bound; both are exactly 0 when all K agree and at most log K.
"""
from __future__ import annotations

import math

import torch
from torch import Tensor


def aleatoric(logvar: Tensor) -> Tensor:
    """Mean predicted variance over indices and output dims: ``logvar [K, N, out]`` -> ``[N]``."""
    return logvar.exp().mean(dim=(0, 2))


def _pairwise_kl(mean: Tensor, logvar: Tensor) -> Tensor:
    """``KL(p_i || p_j)`` for diagonal Gaussians: ``[K, N, d]`` -> ``[N, K, K]``."""
    mu, lv = mean.transpose(0, 1), logvar.transpose(0, 1)  # [N, K, d]
    var = lv.exp()
    diff2 = (mu[:, :, None] - mu[:, None, :]) ** 2
    kl = lv[:, None, :] - lv[:, :, None] + (var[:, :, None] + diff2) / var[:, None, :] - 1
    return 0.5 * kl.sum(-1)


def _pairwise_bhattacharyya(mean: Tensor, logvar: Tensor) -> Tensor:
    """Bhattacharyya distance of diagonal Gaussians: ``[K, N, d]`` -> ``[N, K, K]``."""
    mu, lv = mean.transpose(0, 1), logvar.transpose(0, 1)
    var = lv.exp()
    avg = 0.5 * (var[:, :, None] + var[:, None, :])
    diff2 = (mu[:, :, None] - mu[:, None, :]) ** 2
    d = diff2 / (8 * avg) + 0.5 * (avg.log() - 0.5 * (lv[:, :, None] + lv[:, None, :]))
    return d.sum(-1)


def epistemic_jsd(mean: Tensor, logvar: Tensor, distance: str = "bhattacharyya") -> Tensor:
    """Generalised JSD of K Gaussians per input: ``mean, logvar [K, N, d]`` -> ``[N]`` (nats).

    ``distance`` is ``bhattacharyya`` (lower bound, the default) or ``kl`` (upper bound).
    """
    if distance == "bhattacharyya":
        d = _pairwise_bhattacharyya(mean, logvar)
    elif distance == "kl":
        d = _pairwise_kl(mean, logvar)
    else:
        raise ValueError(f"distance '{distance}' is not one of bhattacharyya, kl")
    k = mean.shape[0]
    log_mean_exp = torch.logsumexp(-d, dim=-1) - math.log(k)  # [N, K]
    return (-log_mean_exp.mean(-1)).clamp_min(0.0)


def epistemic_jsd_monte_carlo(mean: Tensor, logvar: Tensor, samples: int,
                              generator: torch.Generator) -> Tensor:
    """Monte Carlo JSD for checking the closed form: ``[K, N, d]`` -> ``[N]``.

    ``H(mixture)`` is estimated with ``samples`` draws per component (stratified over k); the
    component entropies are exact.
    """
    k, n, d = mean.shape
    std = (0.5 * logvar).exp()
    eps = torch.randn((samples, k, n, d), generator=generator, device=mean.device, dtype=mean.dtype)
    x = mean + std * eps  # [S, K, N, d]: samples from each component
    # log p_j(x) for every sample and component j
    diff = x[:, :, None] - mean[None, None]  # [S, K, J, N, d]
    logp = -0.5 * (diff**2 / logvar.exp() + logvar + math.log(2 * math.pi)).sum(-1)  # [S, K, J, N]
    log_mix = torch.logsumexp(logp, dim=2) - math.log(k)  # [S, K, N]
    h_mix = -log_mix.mean(dim=(0, 1))
    h_comp = 0.5 * (logvar + math.log(2 * math.pi * math.e)).sum(-1).mean(0)
    return h_mix - h_comp


def predictive_nll(mean: Tensor, logvar: Tensor, targets: Tensor) -> Tensor:
    """Negative log-likelihood of ``targets [N, d]`` under the equal-weight mixture of the K
    predicted Gaussians ``mean, logvar [K, N, d]``: ``[N]`` (nats, summed over d)."""
    logp = -0.5 * ((targets - mean) ** 2 / logvar.exp() + logvar + math.log(2 * math.pi)).sum(-1)
    return -(torch.logsumexp(logp, dim=0) - math.log(mean.shape[0]))


@torch.no_grad()
def measure(model, inputs: Tensor, targets: Tensor, num_indices: int,
            generator: torch.Generator) -> tuple[float, float, float]:
    """Mean aleatoric variance, mean epistemic JSD and mean predictive NLL of a
    :class:`~pets_torch.dynamics.DynamicsModel` on transitions ``inputs [N, in]``,
    ``targets [N, out]``; K = ``num_indices`` (B for an ensemble)."""
    mean, logvar = model.predict_all(inputs, num_indices, generator)
    return (float(aleatoric(logvar).mean()), float(epistemic_jsd(mean, logvar).mean()),
            float(predictive_nll(mean, logvar, targets).mean()))
