"""The cross-entropy method of PETS (DESIGN.md section 3), as a pure function of a generator."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
from torch import Tensor


@dataclass(frozen=True)
class CEMConfig:
    """CEM hyperparameters (defaults: the PETS paper's)."""

    population: int = 400
    """Candidate action sequences per iteration."""
    elites: int = 40
    """Lowest-cost candidates refit each iteration."""
    iterations: int = 5
    """Maximum refits per action."""
    alpha: float = 0.1
    """Smoothing: ``new = alpha * old + (1 - alpha) * elite statistic``."""
    min_variance: float = 1e-3
    """Stop early once the largest variance falls below this."""

    def __post_init__(self) -> None:
        if not 0 < self.elites <= self.population:
            raise ValueError(f"elites={self.elites} must be in [1, population={self.population}]")


def truncated_normal(shape: tuple[int, ...], generator: torch.Generator, device: torch.device) -> Tensor:
    """Standard normal samples truncated at +-2 std, by redrawing the rejects (as TF's op does)."""
    out = torch.randn(shape, generator=generator, device=device)
    bad = out.abs() > 2
    while bool(bad.any()):
        redraw = torch.randn(shape, generator=generator, device=device)
        out = torch.where(bad, redraw, out)
        bad = out.abs() > 2
    return out


def cem_optimize(
    cost_fn: Callable[[Tensor], Tensor],
    init_mean: Tensor,
    low: Tensor,
    high: Tensor,
    config: CEMConfig,
    generator: torch.Generator,
) -> Tensor:
    """Minimise ``cost_fn`` over action sequences; returns the final CEM mean ``[H, a]``.

    ``cost_fn`` maps candidates ``[pop, H, a]`` to costs ``[pop]``; NaN costs count as the worst.
    ``init_mean [H, a]`` is the warm start, ``low``/``high [a]`` the action bounds. The variance
    starts at ``(high - low)^2 / 16`` and is capped each iteration so that 2 std stay inside the
    bounds.
    """
    mean = init_mean.clone()
    var = ((high - low) ** 2 / 16).expand_as(mean).clone()
    shape = (config.population, *mean.shape)
    for _ in range(config.iterations):
        if float(var.max()) < config.min_variance:
            break
        capped = torch.minimum(torch.minimum((mean - low) ** 2 / 4, (high - mean) ** 2 / 4), var)
        samples = mean + truncated_normal(shape, generator, mean.device) * capped.sqrt()
        costs = cost_fn(samples)
        costs = torch.nan_to_num(costs, nan=float("inf"))
        elite_idx = torch.topk(costs, config.elites, largest=False, sorted=False).indices
        elites = samples[elite_idx]
        mean = config.alpha * mean + (1 - config.alpha) * elites.mean(0)
        var = config.alpha * var + (1 - config.alpha) * elites.var(0, unbiased=False)
    return mean
