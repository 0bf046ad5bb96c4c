"""The cross-entropy method of PETS (docs/design.md section 3.4) and its sample-efficient variant
iCEM (Pinneri et al. 2020, "Sample-efficient Cross-Entropy Method for Real-time Planning";
docs/design.md section 5), as pure functions of a generator.

One config covers both: its iCEM fields default to the values that make iCEM plain CEM
(white noise, no population decay, no kept elites, the mean executed), so
``CEMConfig()`` is the paper's optimiser and :data:`ICEM_SETTINGS` turns it into iCEM.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import torch
from torch import Tensor

from pets_torch.optimizers import OPTIMIZERS as OPTIMIZERS  # re-exported: --optimizer's choices
from pets_torch.optimizers import PLAIN_CEM, elite_count, optimizer_name


@dataclass(frozen=True)
class CEMConfig:
    """CEM hyperparameters (defaults: the PETS paper's), and iCEM's additions."""

    population: int = 400
    """Candidate action sequences N per iteration (the first iteration's under iCEM)."""
    elite_fraction: float = 0.1
    """Share of the population refit each iteration: the elites K are
    ``max(1, floor(elite_fraction * N))`` (:attr:`elites`), so that a population set on its
    own keeps the share (the paper's 40 of 400)."""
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
    init_std_scale: float = 1.0
    """Scale of the std each plan's sampling starts from, and carried elites' freed steps are
    drawn with: 1 is PETS's ``(high - low) / 4``."""

    def __post_init__(self) -> None:
        if self.population < 1:
            raise ValueError(f"population={self.population} must be >= 1")
        if not 0 < self.elite_fraction <= 1:
            raise ValueError(f"elite_fraction={self.elite_fraction} must be in (0, 1]")
        if self.iterations < 1:
            raise ValueError(f"iterations={self.iterations} must be >= 1")
        if self.population_decay < 1.0:
            raise ValueError(f"population_decay={self.population_decay} must be >= 1")
        if not 0.0 <= self.keep_elites <= 1.0:
            raise ValueError(f"keep_elites={self.keep_elites} must be in [0, 1]")
        if self.noise_beta < 0:
            raise ValueError(f"noise_beta={self.noise_beta} must be >= 0")
        if not self.init_std_scale > 0:
            raise ValueError(f"init_std_scale={self.init_std_scale} must be > 0")

    @property
    def elites(self) -> int:
        """The lowest-cost candidates K refit each iteration: :attr:`elite_fraction` of the
        first iteration's population, the same K in every iteration (iCEM's shrinking ones keep
        at least ``2K``; :func:`pets_torch.optimizers.elite_count`)."""
        return elite_count(self.population, self.elite_fraction)

    @property
    def optimizer(self) -> str:
        """``cem`` or ``icem``, by :func:`pets_torch.optimizers.optimizer_name`."""
        return optimizer_name(self.noise_beta, self.population_decay, self.keep_elites,
                              self.execute_best)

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


ICEM_SETTINGS: dict[str, Any] = {"noise_beta": 2.0, "population_decay": 1.3, "keep_elites": 0.3,
                                 "execute_best": False}
"""What ``--optimizer icem`` changes in a preset's CEM: a peer library's cartpole settings
(mbrl-lib ``pets_icem_cartpole``) for the noise, the decay and the kept elites."""


def with_optimizer(config: CEMConfig, name: str) -> CEMConfig:
    """``config`` as plain CEM (``cem``) or with :data:`ICEM_SETTINGS` (``icem``)."""
    if name == "cem":
        return replace(config, **PLAIN_CEM)
    if name == "icem":
        return replace(config, **ICEM_SETTINGS)
    raise ValueError(f"optimizer '{name}' is not one of {', '.join(OPTIMIZERS)}")


def worst_if_not_finite(costs: Tensor) -> Tensor:
    """``costs`` (any shape) with every NaN, +inf and -inf replaced by +inf, the worst cost.

    (``torch.nan_to_num(c, nan=inf)`` would turn -inf into the most negative float, the best.)"""
    return torch.where(torch.isfinite(costs), costs, torch.full_like(costs, math.inf))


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


MAX_REDRAW_ROUNDS = 10_000
"""Rounds of redrawing after which :func:`truncated_colored_noise` gives up: a whole sequence
must land inside 2 std, which at horizon 50 happens to about 10% of near-white sequences (50%
of brown ones), so this bound is only met by horizons far beyond any plan's."""


def truncated_colored_noise(num: int, horizon: int, act_dim: int, beta: float,
                            generator: torch.Generator, device: torch.device) -> Tensor:
    """:func:`colored_noise` ``[num, horizon, act_dim]`` conditioned on every entry lying
    within +-2 std: the planner's one sampling rule, for CEM (beta 0) and iCEM alike.

    A sequence (one action dimension along the horizon) with an entry outside is redrawn whole,
    so what is kept is still a sample of the coloured process, only conditioned; truncating
    entries one by one would whiten it, and clipping them piles mass on the bounds. White noise's
    entries are independent, so its whole-sequence condition is the per-entry one and beta 0 is
    :func:`truncated_normal` itself; as beta -> 0 the two agree in distribution. Every entry is
    within 2 std; the variance per entry is 0.77 for white noise and falls with beta (about
    0.65 for beta 2 at horizon 25). The condition rejects mostly sequences with large slow
    excursions, so the spectrum comes out a little flatter: slope -1.81 for beta 2 and -0.81
    for beta 1 at horizon 25 (docs/benchmarks.md).
    """
    if beta == 0:
        return truncated_normal((num, horizon, act_dim), generator, device)
    out = colored_noise(num, horizon, act_dim, beta, generator, device)
    bad = (out.abs() > 2).any(dim=1)  # [num, a]: sequences to redraw
    for _ in range(MAX_REDRAW_ROUNDS):
        if not bool(bad.any()):
            return out
        rows = bad.any(dim=1).nonzero().squeeze(1)
        redraw = colored_noise(rows.numel(), horizon, act_dim, beta, generator, device)
        mask = bad[rows].unsqueeze(1)  # [r, 1, a]
        out[rows] = torch.where(mask, redraw, out[rows])
        bad = (out.abs() > 2).any(dim=1)
    raise RuntimeError(f"no coloured sequence of horizon {horizon} (beta {beta}) stayed within "
                       f"2 std in {MAX_REDRAW_ROUNDS} rounds; shorten the horizon")


def initial_var(mean: Tensor, low: Tensor, high: Tensor, scale: float = 1.0) -> Tensor:
    """The variance a plan's sampling starts from, ``(scale * (high - low))^2 / 16`` (PETS's
    reset variance at scale 1), as ``mean [H, a]``'s shape (a view: clone to write)."""
    return ((scale * (high - low)) ** 2 / 16).expand_as(mean)


def capped_var(mean: Tensor, low: Tensor, high: Tensor, var: Tensor) -> Tensor:
    """PETS's cap: ``min((mean - low)^2 / 4, (high - mean)^2 / 4, var)``, so that 2 std
    around ``mean [H, a]`` stay inside the bounds -> ``[H, a]``."""
    return torch.minimum(torch.minimum((mean - low) ** 2 / 4, (high - mean) ** 2 / 4), var)


def initial_std(mean: Tensor, low: Tensor, high: Tensor, scale: float = 1.0) -> Tensor:
    """The std a plan's sampling starts from at ``mean [H, a]``: :func:`initial_var`, capped
    by :func:`capped_var` -> ``[H, a]``."""
    return capped_var(mean, low, high, initial_var(mean, low, high, scale)).sqrt()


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
    elites: Tensor | None = None
    """Every elite of the last iteration run ``[K, H, a]`` (None where no iteration ran): the
    sequences the final distribution was fitted to, where the planner expects to go."""
    elite_costs: Tensor | None = None
    """Their costs ``[K]``, in the same order."""

    def action_sequence(self, config: CEMConfig) -> Tensor:
        """The sequence to execute: the best one seen with ``execute_best``, else the mean."""
        return self.best if config.execute_best else self.mean


def shift_kept(kept: Tensor, steps: int, next_mean: Tensor, low: Tensor, high: Tensor,
               generator: torch.Generator, noise_beta: float = 0.0,
               init_std_scale: float = 1.0) -> Tensor:
    """Kept elites ``[k, H, a]`` advanced by ``steps`` executed actions, for the plan warm-started
    at ``next_mean [H, a]``.

    The freed last ``steps`` are drawn from that plan's own sampling distribution at its last
    steps (mean ``next_mean[-steps:]``, std :func:`initial_std` at ``init_std_scale``, the same
    truncated noise of exponent ``noise_beta``), as iCEM's authors do: a carried elite then
    differs from a fresh sample only where it was optimised, not by a random tail that no
    distribution proposed."""
    if kept.shape[0] == 0:
        return kept
    tail_mean = next_mean[-steps:]
    noise = truncated_colored_noise(kept.shape[0], steps, kept.shape[2], noise_beta, generator,
                                    kept.device)
    tail = tail_mean + noise * initial_std(tail_mean, low, high, init_std_scale)
    return torch.cat([kept[:, steps:], tail], dim=1)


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
    variance starts at ``(config.init_std_scale * (high - low))^2 / 16`` (PETS's at 1) and is
    capped each iteration so that 2 std stay inside the bounds (so a scale above 1 changes
    nothing where the mean is mid-range); every sample is drawn by
    :func:`truncated_colored_noise` (noise within 2 std, white for CEM), so the noise exponent
    is the only difference between the two.
    Every non-finite cost (NaN, +-inf) counts as the worst: a cost can only reach -inf by a
    diverged rollout, which must not win.
    """
    mean = init_mean.clone()
    var = initial_var(mean, low, high, config.init_std_scale).clone()
    num_kept = config.kept_count()
    kept = carried if carried is not None and num_kept else init_mean.new_empty((0, *mean.shape))
    best, best_cost = mean, math.inf
    elites, elite_cost = None, None
    for i in range(config.iterations):
        if float(var.max()) < config.min_variance:
            break
        capped = capped_var(mean, low, high, var)
        shape = (config.population_at(i), *mean.shape)
        noise = truncated_colored_noise(shape[0], shape[1], shape[2], config.noise_beta,
                                        generator, mean.device)
        samples = mean + noise * capped.sqrt()
        extra = [kept]
        if config.execute_best and i == config.iterations - 1:
            extra.append(mean[None])
        if any(e.shape[0] for e in extra):
            samples = torch.cat([samples, *extra])
        costs = worst_if_not_finite(cost_fn(samples))
        elite_cost, elite_idx = torch.topk(costs, config.elites, largest=False,
                                           sorted=num_kept > 0 or config.execute_best)
        elites = samples[elite_idx]
        if config.execute_best and float(elite_cost[0]) < best_cost:
            best, best_cost = elites[0], float(elite_cost[0])
        kept = elites[:num_kept]
        mean = config.alpha * mean + (1 - config.alpha) * elites.mean(0)
        var = config.alpha * var + (1 - config.alpha) * elites.var(0, unbiased=False)
    return PlanResult(mean, best, kept, elites, elite_cost)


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
