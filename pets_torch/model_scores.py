"""Scores of a dynamics model as a predictive distribution, beside the returns it plans for.

Any :class:`~pets_torch.dynamics.DynamicsModel` is scored through ``predict_all``: K epistemic
indices (an ensemble's B members, or K index samples of an epinet) evaluated at the same inputs,
the same index shared by every row, so that a joint score can ask whether one index explains a
whole set of transitions.

- Marginal NLL: ``-log mean_k p(y | x, k)`` per transition, averaged.
- Joint NLL at ``tau`` (Osband et al., "Evaluating high-order predictive distributions"): for a
  set of ``tau`` transitions, ``-log mean_k prod_i p(y_i | x_i, k) / tau``. Equal to the marginal
  one for a model whose indices agree; lower where the indices capture errors that the
  transitions share, higher where the indices disagree in ways the data do not.
- Joint sets of three kinds: random transitions (barely joint), dyadic sets (``tau`` transitions
  drawn from the neighbourhoods of 2 anchors, as the ENN testbed's dyadic sampling), and ``tau``
  consecutive steps of one episode (what a planner's rollout needs).
- Epistemic spread: the variance over indices of the predicted mean; calibration: how that
  variance tracks the squared error of the index-mean across inputs.
- Centred NLL: the marginal NLL with the indices' means moved onto their mean, so that the
  difference says whether the spread of the means, rather than the mean and the variances,
  earns a model its score.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from pets_torch.uncertainty import predictive_nll


def log_likelihoods(mean: Tensor, logvar: Tensor, targets: Tensor) -> Tensor:
    """``log p(y_n | x_n, k)`` summed over dims: ``mean, logvar [K, N, d]``, ``targets [N, d]``
    -> ``[K, N]``."""
    return -0.5 * ((targets - mean) ** 2 / logvar.exp() + logvar + math.log(2 * math.pi)).sum(-1)


def joint_nll(mean: Tensor, logvar: Tensor, targets: Tensor, sets: Tensor) -> Tensor:
    """Joint NLL per transition of each set: ``sets [G, tau]`` row numbers into
    ``mean, logvar [K, N, d]``, ``targets [N, d]`` -> ``[G]``, nats per transition,
    ``-log mean_k prod_i p(y_i | x_i, k) / tau``."""
    logp = log_likelihoods(mean, logvar, targets)  # [K, N]
    joint = logp[:, sets].sum(-1)  # [K, G]
    return -(torch.logsumexp(joint, 0) - math.log(mean.shape[0])) / sets.shape[1]


def random_sets(num_rows: int, tau: int, num_sets: int, generator: torch.Generator) -> Tensor:
    """``[G, tau]`` sets of distinct random rows of ``num_rows``."""
    keys = torch.rand(num_sets, num_rows, generator=generator, device=generator.device)
    return keys.argsort(dim=1)[:, :tau].cpu()


def dyadic_sets(inputs: Tensor, tau: int, num_sets: int, generator: torch.Generator,
                neighbours: int | None = None) -> Tensor:
    """``[G, tau]`` dyadic sets: per set, 2 random anchor rows of ``inputs [N, in]`` and ``tau``
    rows drawn with replacement from the ``neighbours`` nearest rows of each anchor (half each;
    distances on inputs standardised per column; default ``neighbours = tau``). A model must know
    that its errors on nearly the same inputs are one error to score well on such a set."""
    n = inputs.shape[0]
    k = min(n, neighbours or tau)
    z = (inputs - inputs.mean(0)) / inputs.std(0).clamp_min(1e-12)
    anchors = torch.randint(n, (num_sets, 2), generator=generator, device=generator.device).cpu()
    near = torch.cdist(z[anchors.reshape(-1)].cpu(), z.cpu()).topk(k, largest=False).indices
    near = near.view(num_sets, 2, k)
    pick = torch.randint(k, (num_sets, tau), generator=generator, device=generator.device).cpu()
    side = torch.arange(tau) % 2
    return near[torch.arange(num_sets)[:, None], side[None], pick]


def consecutive_sets(episode_lengths: list[int], tau: int) -> Tensor:
    """``[G, tau]`` windows of ``tau`` consecutive rows that stay inside one episode, for rows
    that are episodes of ``episode_lengths`` laid end to end; windows do not overlap."""
    sets, start = [], 0
    for length in episode_lengths:
        for lo in range(start, start + length - tau + 1, tau):
            sets.append(torch.arange(lo, lo + tau))
        start += length
    if not sets:
        raise ValueError(f"no episode of {episode_lengths} has tau={tau} steps")
    return torch.stack(sets)


def spearman(a: Tensor, b: Tensor) -> float:
    """Spearman rank correlation of two ``[N]`` tensors (ties broken by order)."""
    ra = a.argsort().argsort().double()
    rb = b.argsort().argsort().double()
    return float(torch.corrcoef(torch.stack([ra, rb]))[0, 1])


@dataclass(frozen=True)
class Calibration:
    """How the predicted epistemic variance tracks the index-mean's squared error."""

    predicted: tuple[float, ...]
    """Mean predicted epistemic variance per bin (bins of equal count, ascending)."""
    observed: tuple[float, ...]
    """Mean squared error of the index-mean per bin."""
    rank_correlation: float
    """Spearman correlation of the two over inputs (1: the spread ranks inputs as the errors
    do)."""


def calibration(epistemic_var: Tensor, squared_error: Tensor, bins: int = 10) -> Calibration:
    """Bins the inputs by ``epistemic_var [N]`` and compares each bin's mean with the mean of
    ``squared_error [N]`` there (both per input, averaged over output dims)."""
    order = epistemic_var.argsort()
    chunks = [c for c in order.chunk(bins) if c.numel()]
    return Calibration(tuple(float(epistemic_var[c].mean()) for c in chunks),
                       tuple(float(squared_error[c].mean()) for c in chunks),
                       spearman(epistemic_var, squared_error))


@dataclass(frozen=True)
class Scores:
    """A model's scores on one set of held-out transitions (nats per transition)."""

    mse: float
    """Mean squared error of the index-mean prediction, per output dimension."""
    marginal_nll: float
    """Mean ``-log mean_k p(y | x, k)``."""
    centred_nll: float
    """The marginal NLL with every index's mean moved onto the index-mean, each keeping its
    variance: ``marginal_nll - centred_nll`` is what the spread of the means adds (negative
    where it helps, positive where the indices disagree more than the errors do)."""
    joint_random: float
    """Joint NLL at ``tau`` over random sets."""
    joint_dyadic: float
    """Joint NLL at ``tau`` over dyadic sets."""
    joint_consecutive: float | None
    """Joint NLL over ``tau`` consecutive steps; None without episode boundaries."""
    epistemic_var: float
    """Mean over inputs and dims of the variance over indices of the predicted mean."""
    aleatoric_var: float
    """Mean predicted variance."""
    calibration: Calibration
    """:func:`calibration` of the epistemic variance against the squared error."""
    tau: int
    """Transitions per joint set."""
    num_indices: int
    """K, the indices each score averages over."""


@torch.no_grad()
def score(model, inputs: Tensor, targets: Tensor, generator: torch.Generator, *,
          tau: int = 10, num_indices: int = 32, num_sets: int = 200,
          episode_lengths: list[int] | None = None, bins: int = 10) -> Scores:
    """Every score of ``model`` (a :class:`~pets_torch.dynamics.DynamicsModel`) on held-out
    transitions ``inputs [N, in]``, ``targets [N, out]`` (model inputs and processed targets).
    ``episode_lengths`` lays the rows out as episodes for the consecutive-step score."""
    mean, logvar = model.predict_all(inputs, num_indices, generator)
    mean, logvar, targets = mean.double(), logvar.double(), targets.double()
    centre = mean.mean(0)
    squared_error = ((centre - targets) ** 2).mean(-1)
    epistemic = mean.var(0, unbiased=False).mean(-1)
    n = inputs.shape[0]
    consecutive = None
    if episode_lengths is not None:
        consecutive = float(joint_nll(mean, logvar, targets,
                                      consecutive_sets(episode_lengths, tau)).mean())
    return Scores(
        mse=float(squared_error.mean()),
        marginal_nll=float(predictive_nll(mean, logvar, targets).mean()),
        centred_nll=float(predictive_nll(centre.expand_as(mean), logvar, targets).mean()),
        joint_random=float(joint_nll(mean, logvar, targets,
                                     random_sets(n, tau, num_sets, generator)).mean()),
        joint_dyadic=float(joint_nll(mean, logvar, targets,
                                     dyadic_sets(inputs, tau, num_sets, generator)).mean()),
        joint_consecutive=consecutive,
        epistemic_var=float(epistemic.mean()),
        aleatoric_var=float(logvar.exp().mean()),
        calibration=calibration(epistemic.float(), squared_error.float(), bins),
        tau=tau, num_indices=mean.shape[0],
    )
