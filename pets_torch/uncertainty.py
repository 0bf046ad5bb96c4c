"""Aleatoric and epistemic uncertainty of K predicted Gaussians (docs/design.md section 7).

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
from collections.abc import Callable
from typing import NamedTuple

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


def _symmetric_by_shift(pair: Callable[[slice, slice], Tensor], k: int, n: int,
                        like: Tensor) -> Tensor:
    """The ``[N, K, K]`` matrix of a symmetric pairwise distance with a zero diagonal, built
    from its K - 1 upper diagonals: ``pair(a, b)`` gives ``[N, K - s]`` distances between
    components ``a = 0..K-s-1`` and ``b = s..K-1``. Only the K (K - 1) / 2 pairs are computed,
    on slices (no gathers); the bonus evaluates this at every particle and step."""
    full = like.new_zeros(n, k, k)
    for shift in range(1, k):
        d = pair(slice(0, k - shift), slice(shift, k))
        torch.diagonal(full, offset=shift, dim1=1, dim2=2).copy_(d)
        torch.diagonal(full, offset=-shift, dim1=1, dim2=2).copy_(d)
    return full


def _pairwise_bhattacharyya(mean: Tensor, logvar: Tensor) -> Tensor:
    """Bhattacharyya distance of diagonal Gaussians: ``[K, N, d]`` -> ``[N, K, K]``."""
    mu, lv = mean.transpose(0, 1), logvar.transpose(0, 1)  # [N, K, d]
    var = lv.exp()

    def pair(a: slice, b: slice) -> Tensor:
        avg = 0.5 * (var[:, a] + var[:, b])
        d = (mu[:, a] - mu[:, b]).square_().div_(8 * avg)
        return d.add_(0.5 * (avg.log_() - 0.5 * (lv[:, a] + lv[:, b]))).sum(-1)

    return _symmetric_by_shift(pair, mean.shape[0], mean.shape[1], mean)


def _pairwise_shared_variance(mean: Tensor, logvar: Tensor) -> Tensor:
    """``sum_d (mu_i - mu_j)^2 / (8 var)`` for K Gaussians sharing one variance ``logvar [N, d]``:
    ``mean [K, N, d]`` -> ``[N, K, K]``. With equal variances the Bhattacharyya distance is
    exactly this (its log terms cancel) and KL is 4x it: a third of the general case's work."""
    scaled = mean.transpose(0, 1) * torch.rsqrt(8 * logvar.exp())[:, None]  # [N, K, d]

    def pair(a: slice, b: slice) -> Tensor:
        return (scaled[:, a] - scaled[:, b]).square_().sum(-1)

    return _symmetric_by_shift(pair, mean.shape[0], mean.shape[1], mean)


def epistemic_jsd(mean: Tensor, logvar: Tensor, distance: str = "bhattacharyya") -> Tensor:
    """Generalised JSD of K Gaussians per input: ``mean, logvar [K, N, d]`` -> ``[N]`` (nats).

    ``distance`` is ``bhattacharyya`` (lower bound, the default) or ``kl`` (upper bound).
    A ``logvar`` broadcast over K (stride 0 in its first dimension, as the epinet's
    ``predict_all`` returns it: one variance for every index) takes a closed form that is
    several times cheaper; the value is the same.
    """
    if distance not in ("bhattacharyya", "kl"):
        raise ValueError(f"distance '{distance}' is not one of bhattacharyya, kl")
    if logvar.stride(0) == 0 or mean.shape[0] == 1:
        d = _pairwise_shared_variance(mean, logvar[0])
        d = d if distance == "bhattacharyya" else 4 * d
    elif distance == "bhattacharyya":
        d = _pairwise_bhattacharyya(mean, logvar)
    else:
        d = _pairwise_kl(mean, logvar)
    k = mean.shape[0]
    log_mean_exp = torch.logsumexp(-d, dim=-1) - math.log(k)  # [N, K]
    return (-log_mean_exp.mean(-1)).clamp_min(0.0)


def total_variance(mean: Tensor, logvar: Tensor) -> Tensor:
    """Variance of the equal-weight mixture of K Gaussians, averaged over output dims:
    ``mean, logvar [K, N, d]`` -> ``[N]`` (target units squared; docs/design.md section 11.2).

    ``mean_k var_k + mean_k (mu_k - mean_j mu_j)^2``: the aleatoric part (7.1) plus the spread of
    the K means (the population variance over K). It is the expected squared error of the
    mixture's mean, what prediction-error curiosity rewards; unlike the JSD it keeps the
    irreducible noise, so it does not shrink with data where the env is noisy."""
    spread = mean.var(dim=0, unbiased=False)  # [N, d]
    return (logvar.exp().mean(dim=0) + spread).mean(dim=-1)


BONUS_KINDS = ("epistemic", "variance")
"""What the planning bonus measures (:func:`bonus_measure`)."""


def bonus_measure(kind: str | None) -> Callable[[Tensor, Tensor], Tensor]:
    """The measure a planning bonus multiplies: ``None`` or ``epistemic`` -> :func:`epistemic_jsd`
    (nats), ``variance`` -> :func:`total_variance`; each ``[K, N, d], [K, N, d] -> [N]``."""
    if kind is None or kind == "epistemic":
        return epistemic_jsd
    if kind == "variance":
        return total_variance
    raise ValueError(f"bonus kind '{kind}' is not one of {', '.join(BONUS_KINDS)}")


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


BOUND_TOLERANCE = 0.1
"""Distance (nats of log-variance) from a soft bound within which a prediction counts as
sitting on it (:func:`share_at_bounds`)."""


def share_at_bounds(logvar: Tensor, max_logvar: Tensor, min_logvar: Tensor,
                    tolerance: float = BOUND_TOLERANCE) -> float:
    """Share of the predicted log-variances ``logvar [..., out]`` within ``tolerance`` of the
    soft bounds ``max_logvar [out]`` or ``min_logvar [out]``. Near 1: the variance head no
    longer depends on its input (it is pinned at a bound)."""
    near = ((logvar - min_logvar).abs() < tolerance) | ((max_logvar - logvar).abs() < tolerance)
    return float(near.float().mean())


class Measures(NamedTuple):
    """What :func:`measure` reports of a model on a set of transitions."""

    aleatoric: float
    """Mean predicted variance."""
    epistemic: float
    """Mean generalised JSD of the K predictions (nats)."""
    nll: float
    """Mean NLL of the targets under the K predictions' mixture (nats per transition)."""
    bound_gap: float | None
    """Smallest ``max_logvar - min_logvar`` over output dimensions; ``None`` for a model
    without learned bounds."""
    at_bound: float | None
    """:func:`share_at_bounds` of the predictions; ``None`` without learned bounds."""


@torch.no_grad()
def measure(model, inputs: Tensor, targets: Tensor, num_indices: int,
            generator: torch.Generator) -> Measures:
    """Aleatoric variance, epistemic JSD, predictive NLL and the state of the log-variance
    bounds of a :class:`~pets_torch.dynamics.DynamicsModel` on transitions ``inputs [N, in]``,
    ``targets [N, out]``; K = ``num_indices`` (B for an ensemble). The bounds come from the
    model's ``logvar_bounds()`` where it has one: ``(max [out], min [out])``, or per network
    ``[B, out]`` for a model whose K indices are B networks' in turn."""
    mean, logvar = model.predict_all(inputs, num_indices, generator)
    gap = at_bound = None
    bounds = getattr(model, "logvar_bounds", None)
    if bounds is not None:
        max_lv, min_lv = (b.to(logvar.device) for b in bounds())
        gap = float((max_lv - min_lv).min())
        if max_lv.ndim == 2:  # bounds per network [B, out], indices network-major [B * k, ...]
            at_bound = share_at_bounds(logvar.reshape(max_lv.shape[0], -1, *logvar.shape[1:]),
                                       max_lv[:, None, None], min_lv[:, None, None])
        else:
            at_bound = share_at_bounds(logvar, max_lv, min_lv)
    return Measures(float(aleatoric(logvar).mean()), float(epistemic_jsd(mean, logvar).mean()),
                    float(predictive_nll(mean, logvar, targets).mean()), gap, at_bound)
