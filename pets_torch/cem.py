"""The cross-entropy method of PETS (docs/design.md section 3.4) and its sample-efficient variant
iCEM (Pinneri et al. 2020, "Sample-efficient Cross-Entropy Method for Real-time Planning";
docs/design.md section 5), as pure functions of a generator.

One config covers both: its iCEM fields default to the values that make iCEM plain CEM
(white noise, no population decay, no kept elites, the mean executed), so
``CEMConfig()`` is the paper's optimiser and :data:`ICEM_SETTINGS` turns it into iCEM.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import torch
from torch import Tensor

OPTIMIZERS = ("cem", "icem")


@dataclass(frozen=True)
class CEMConfig:
    """CEM hyperparameters (defaults: the PETS paper's), and iCEM's additions."""

    population: int = 400
    """Candidate action sequences per iteration (the first iteration's under iCEM)."""
    elites: int = 40
    """Lowest-cost candidates refit each iteration (K)."""
    iterations: int = 5
    """Maximum refits per action."""
    alpha: float = 0.1
    """Smoothing: ``new = alpha * old + (1 - alpha) * elite statistic``."""
    min_variance: float = 1e-3
    """Stop early once the largest variance falls below this."""
    noise_beta: float = 0.0
    """iCEM: exponent of the samples' power spectrum ``1/f^beta`` along the horizon (0: white
    noise, as CEM; 2: smooth, brown noise)."""
    population_decay: float = 1.0
    """iCEM: gamma; iteration i samples ``max(population * gamma^-i, 2 * elites)`` candidates."""
    keep_elites: float = 0.0
    """iCEM: share of the elites carried into the next iteration and, shifted by the executed
    steps, into the first iteration of the next plan."""
    execute_best: bool = False
    """iCEM: execute the lowest-cost sequence seen in the plan instead of the final mean (the
    mean is then also a candidate of the last iteration)."""

    def __post_init__(self) -> None:
        if not 0 < self.elites <= self.population:
            raise ValueError(f"elites={self.elites} must be in [1, population={self.population}]")
        if self.iterations < 1:
            raise ValueError(f"iterations={self.iterations} must be >= 1")
        if self.population_decay < 1.0:
            raise ValueError(f"population_decay={self.population_decay} must be >= 1")
        if not 0.0 <= self.keep_elites <= 1.0:
            raise ValueError(f"keep_elites={self.keep_elites} must be in [0, 1]")
        if self.noise_beta < 0:
            raise ValueError(f"noise_beta={self.noise_beta} must be >= 0")

    @property
    def optimizer(self) -> str:
        """``cem`` when every iCEM field has its plain-CEM value, else ``icem``."""
        plain = (self.noise_beta == 0 and self.population_decay == 1 and self.keep_elites == 0
                 and not self.execute_best)
        return "cem" if plain else "icem"

    def population_at(self, iteration: int) -> int:
        """Fresh samples of iteration ``i`` (0-based): ``max(N0 * gamma^-i, 2K)``, at most N0."""
        n = int(self.population * self.population_decay ** -iteration)
        return min(self.population, max(n, 2 * self.elites))

    def samples_per_plan(self) -> int:
        """Candidates scored in a plan that runs every iteration (kept elites and the mean
        included): the network passes per action divided by particles x horizon."""
        kept = self.kept_count()
        total = sum(self.population_at(i) for i in range(self.iterations))
        total += kept * self.iterations  # the shifted ones into iteration 0, then each refit's
        return total + (1 if self.execute_best else 0)

    def kept_count(self) -> int:
        """Elites carried over: ``ceil(keep_elites * K)``."""
        return math.ceil(self.keep_elites * self.elites)


ICEM_SETTINGS = {"noise_beta": 2.0, "population_decay": 1.3, "keep_elites": 0.3,
                 "execute_best": False}
"""What ``--optimizer icem`` changes in a preset's CEM: a peer library's cartpole settings
(mbrl-lib ``pets_icem_cartpole``) for the noise, the decay and the kept elites."""


def with_optimizer(config: CEMConfig, name: str) -> CEMConfig:
    """``config`` as plain CEM (``cem``) or with :data:`ICEM_SETTINGS` (``icem``)."""
    if name == "cem":
        return replace(config, noise_beta=0.0, population_decay=1.0, keep_elites=0.0,
                       execute_best=False)
    if name == "icem":
        return replace(config, **ICEM_SETTINGS)
    raise ValueError(f"optimizer '{name}' is not one of {', '.join(OPTIMIZERS)}")


def truncated_normal(shape: tuple[int, ...], generator: torch.Generator, device: torch.device) -> Tensor:
    """Standard normal samples truncated at +-2 std, by redrawing the rejects (as TF's op does)."""
    out = torch.randn(shape, generator=generator, device=device)
    bad = out.abs() > 2
    while bool(bad.any()):
        redraw = torch.randn(shape, generator=generator, device=device)
        out = torch.where(bad, redraw, out)
        bad = out.abs() > 2
    return out


def colored_noise(num: int, horizon: int, act_dim: int, beta: float,
                  generator: torch.Generator, device: torch.device) -> Tensor:
    """Unit-variance Gaussian noise ``[num, horizon, act_dim]`` whose power spectrum along the
    horizon is ``1/f^beta`` (iCEM's samples; beta 0 is white noise).

    White noise is shaped in the frequency domain by ``f^(-beta/2)``, the zero frequency given
    the lowest nonzero one's weight (``1/H``), and divided by the filter's exact time-domain
    gain, so every entry has variance 1.
    """
    white = torch.randn(num, act_dim, horizon, generator=generator, device=device)
    freqs = torch.fft.rfftfreq(horizon, device=device)
    freqs[0] = 1.0 / horizon
    shape = freqs ** (-beta / 2)
    gain = torch.fft.irfft(shape.to(torch.complex64), n=horizon).norm()  # impulse response norm
    colored = torch.fft.irfft(torch.fft.rfft(white) * shape, n=horizon) / gain
    return colored.transpose(1, 2)


@dataclass(frozen=True)
class PlanResult:
    """What one optimisation returns."""

    mean: Tensor
    """Final sampling mean ``[H, a]`` (what CEM executes)."""
    best: Tensor
    """Lowest-cost candidate scored ``[H, a]`` with ``execute_best`` (else the initial mean)."""
    kept: Tensor
    """The final iteration's best elites ``[k, H, a]`` (k = ``kept_count``; 0 rows for CEM), for
    the next plan after :func:`shift_kept`."""

    def action_sequence(self, config: CEMConfig) -> Tensor:
        """The sequence to execute: the best one seen with ``execute_best``, else the mean."""
        return self.best if config.execute_best else self.mean


def shift_kept(kept: Tensor, steps: int, low: Tensor, high: Tensor, generator: torch.Generator
               ) -> Tensor:
    """Kept elites ``[k, H, a]`` advanced by ``steps`` executed actions; the freed last steps are
    drawn uniformly within the bounds (iCEM resamples them)."""
    if kept.shape[0] == 0:
        return kept
    tail = torch.rand((kept.shape[0], steps, kept.shape[2]), generator=generator,
                      device=kept.device)
    return torch.cat([kept[:, steps:], low + tail * (high - low)], dim=1)


def plan_actions(
    cost_fn: Callable[[Tensor], Tensor],
    init_mean: Tensor,
    low: Tensor,
    high: Tensor,
    config: CEMConfig,
    generator: torch.Generator,
    carried: Tensor | None = None,
) -> PlanResult:
    """Minimise ``cost_fn`` over action sequences by CEM, or iCEM when its fields are set.

    ``cost_fn`` maps candidates ``[pop, H, a]`` to costs ``[pop]``; NaN costs count as the worst.
    ``init_mean [H, a]`` is the warm start, ``low``/``high [a]`` the action bounds, ``carried
    [k, H, a]`` the previous plan's kept elites already shifted (iCEM; joins iteration 0). The
    variance starts at ``(high - low)^2 / 16`` and is capped each iteration so that 2 std stay
    inside the bounds; CEM's samples are truncated at 2 std, iCEM's coloured ones clipped there.
    """
    mean = init_mean.clone()
    var = ((high - low) ** 2 / 16).expand_as(mean).clone()
    num_kept = config.kept_count()
    kept = carried if carried is not None and num_kept else init_mean.new_empty((0, *mean.shape))
    best, best_cost = mean, math.inf
    for i in range(config.iterations):
        if float(var.max()) < config.min_variance:
            break
        capped = torch.minimum(torch.minimum((mean - low) ** 2 / 4, (high - mean) ** 2 / 4), var)
        shape = (config.population_at(i), *mean.shape)
        if config.noise_beta == 0:
            noise = truncated_normal(shape, generator, mean.device)
        else:
            noise = colored_noise(shape[0], shape[1], shape[2], config.noise_beta, generator,
                                  mean.device).clamp_(-2, 2)
        samples = mean + noise * capped.sqrt()
        extra = [kept]
        if config.execute_best and i == config.iterations - 1:
            extra.append(mean[None])
        if any(e.shape[0] for e in extra):
            samples = torch.cat([samples, *extra])
        costs = torch.nan_to_num(cost_fn(samples), nan=float("inf"))
        elite_cost, elite_idx = torch.topk(costs, config.elites, largest=False,
                                           sorted=num_kept > 0 or config.execute_best)
        elites = samples[elite_idx]
        if config.execute_best and float(elite_cost[0]) < best_cost:
            best, best_cost = elites[0], float(elite_cost[0])
        kept = elites[:num_kept]
        mean = config.alpha * mean + (1 - config.alpha) * elites.mean(0)
        var = config.alpha * var + (1 - config.alpha) * elites.var(0, unbiased=False)
    return PlanResult(mean, best, kept)


def cem_optimize(
    cost_fn: Callable[[Tensor], Tensor],
    init_mean: Tensor,
    low: Tensor,
    high: Tensor,
    config: CEMConfig,
    generator: torch.Generator,
) -> Tensor:
    """The final mean ``[H, a]`` of :func:`plan_actions` with no carried elites."""
    return plan_actions(cost_fn, init_mean, low, high, config, generator).mean
