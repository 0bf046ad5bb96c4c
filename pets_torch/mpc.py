"""Model-predictive control: CEM over action sequences scored by trajectory sampling."""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch
from torch import Tensor

from pets_torch.cem import CEMConfig, PlanResult, plan_actions, shift_kept, worst_if_not_finite
from pets_torch.dynamics import DynamicsModel
from pets_torch.tasks.task import Task, never_terminates
from pets_torch.uncertainty import BONUS_KINDS, bonus_measure
from pets_torch.value import ValueConfig

PROPAGATIONS = ("ts1", "tsinf", "expectation")
SPREAD_EPISODES = ("all", "train", "eval")
"""Values of :attr:`PlannerConfig.index_spread_in`: which of a run's episodes the spread
weight plans."""


@dataclass(frozen=True)
class PlannerConfig:
    """How each action is planned."""

    horizon: int = 25
    """Plan length H in steps."""
    num_particles: int = 20
    """P particles per candidate; a multiple of the ensemble size for TS1/TS-infinity."""
    propagation: str = "tsinf"
    """``ts1`` (index redrawn every step), ``tsinf`` (index fixed per plan) or ``expectation``
    (deterministic mean over the index distribution, one particle per candidate)."""
    cem: CEMConfig = field(default_factory=CEMConfig)
    """The optimiser's settings: CEM, or iCEM when its fields are set (:mod:`pets_torch.cem`)."""
    epistemic_bonus: float = 0.0
    """beta: adds ``beta * JSD`` (the epistemic uncertainty of the model at each particle's
    state-action, :func:`pets_torch.uncertainty.epistemic_jsd`) to the reward at every step of
    every particle; > 0 explores, < 0 is risk-averse, 0 is plain PETS."""
    bonus_indices: int = 8
    """K, the epistemic indices the bonus compares (an ensemble always uses its B members)."""
    bonus_kind: str | None = None
    """What ``epistemic_bonus`` multiplies: ``None`` (or ``epistemic``) the JSD of the K
    predictions; ``variance`` their mixture's total variance, aleatoric plus epistemic
    (:func:`pets_torch.uncertainty.total_variance`, prediction-error curiosity; docs/design.md
    section 11.2). None rather than a name by default, so that a ``config.json`` written before
    the setting existed reads as the same settings."""
    terminal_value: ValueConfig | None = None
    """Adds ``gamma^H V(s_H)`` at the horizon's end of every particle still alive, V learned
    from the buffer (:class:`pets_torch.value.TerminalValue`; docs/design.md section 11.1);
    None: plain PETS, the rewards inside the horizon only."""
    replan_every: int = 1
    """Run CEM every this many steps and execute that many actions of each plan in between
    (1 is PETS; larger values trade control quality for speed on long, slow tasks)."""
    index_spread_weight: float = 0.0
    """kappa: scores a plan by ``mean_i R_i + kappa * std_i R_i`` over the epistemic indices
    instead of the mean over particles, ``R_i`` the mean return of the particles that carry
    index ``i`` (:func:`index_spread_score`, :meth:`DynamicsModel.index_groups`; docs/design.md
    section 11.5); < 0 is pessimistic (risk-averse), > 0 optimistic (an upper confidence
    bound), 0 is PETS's score. TS-infinity only: it keeps each particle's index for the plan."""
    index_spread_in: str = "all"
    """Which episodes of a run plan with ``index_spread_weight``: ``all``; ``train`` (the
    training episodes only, the evaluation episodes of ``eval_every`` plan with PETS's score, as
    they plan without the epistemic bonus: an optimistic score explores, evaluation exploits);
    or ``eval`` (the evaluation episodes only; the training episodes plan with PETS's score)."""

    def __post_init__(self) -> None:
        if self.propagation not in PROPAGATIONS:
            raise ValueError(f"propagation '{self.propagation}' is not one of {', '.join(PROPAGATIONS)}")
        if self.horizon < 1 or self.num_particles < 1:
            raise ValueError(f"horizon={self.horizon} and num_particles={self.num_particles} must be >= 1")
        if not 1 <= self.replan_every <= self.horizon:
            raise ValueError(f"replan_every={self.replan_every} must be in [1, horizon={self.horizon}]")
        if self.bonus_kind is not None:
            if self.bonus_kind not in BONUS_KINDS:
                raise ValueError(f"bonus kind '{self.bonus_kind}' is not one of {', '.join(BONUS_KINDS)}")
            if not self.epistemic_bonus:
                raise ValueError(f"bonus kind '{self.bonus_kind}' needs a bonus beta != 0")
        if self.index_spread_weight and self.propagation != "tsinf":
            raise ValueError(f"index_spread_weight={self.index_spread_weight:g} needs propagation "
                             f"tsinf, which keeps a particle's index for the plan (got "
                             f"{self.propagation})")
        if self.index_spread_in not in SPREAD_EPISODES:
            raise ValueError(f"index_spread_in '{self.index_spread_in}' is not one of "
                             f"{', '.join(SPREAD_EPISODES)}")
        if self.index_spread_in != "all" and not self.index_spread_weight:
            raise ValueError(f"index_spread_in '{self.index_spread_in}' needs an "
                             "index_spread_weight != 0")

    def for_training(self) -> PlannerConfig:
        """The settings a run's training episodes plan with: these, but PETS's score where the
        index spread is for the evaluation episodes only (``index_spread_in`` ``eval``)."""
        if self.index_spread_in == "eval":
            return replace(self, index_spread_weight=0.0, index_spread_in="all")
        return self

    def for_evaluation(self) -> PlannerConfig:
        """The settings a run's evaluation episodes plan with: these without the epistemic
        bonus, and without the index spread where it is for the training episodes only."""
        plain = replace(self, epistemic_bonus=0.0, bonus_kind=None)
        if self.index_spread_in == "train":
            return replace(plain, index_spread_weight=0.0, index_spread_in="all")
        return plain


def rollout_returns(
    task: Task,
    model: DynamicsModel,
    obs: Tensor,
    actions: Tensor,
    num_particles: int,
    propagation: str,
    generator: torch.Generator,
    epistemic_bonus: float = 0.0,
    bonus_indices: int = 8,
    bonus_kind: str | None = None,
    terminal_value: Callable[[Tensor], Tensor] | None = None,
    value_discount: float = 1.0,
    by_index: bool = False,
) -> Tensor:
    """Sum of predicted rewards per particle: ``obs [o]``, ``actions [C, H, a]`` -> ``[C, P]``.

    Particle ``c * P + p`` of the result follows candidate ``c``. The epistemic index is drawn
    once (TS-inf) or every step (TS1); aleatoric noise is sampled every step; under
    ``expectation`` P is 1 and the mean over indices is propagated without noise. Rewards stop
    after a predicted termination. With ``epistemic_bonus`` beta, each step's reward gains
    ``beta * JSD`` of ``bonus_indices`` predictions at the particle's model input (``bonus_kind``
    ``variance``: ``beta *`` their total variance). With ``terminal_value`` V, each particle
    still alive after the horizon gains ``value_discount^H * V(s_H)`` (``s_H [N, o] -> [N]``).

    Under TS-inf the particles are put once, for the whole plan, in the row order the model
    evaluates fastest (:meth:`DynamicsModel.group`: member-major for the ensemble), so no step
    gathers or scatters rows; the returns are put back in candidate-major order at the end.
    With ``by_index`` (TS-inf only) the result is instead the mean return of the particles that
    carry each index, ``[C, G]`` float64: ``[c, g]`` averages candidate ``c``'s ``P / G``
    particles of index group ``g`` (:meth:`DynamicsModel.index_groups`).
    """
    if by_index and propagation != "tsinf":
        raise ValueError(f"returns by index need propagation tsinf (got {propagation})")
    total, drawn = _particle_returns(task, model, obs, actions, num_particles, propagation,
                                     generator, epistemic_bonus, bonus_indices, bonus_kind,
                                     terminal_value, value_discount)
    c = actions.shape[0]
    p = total.shape[0] // c
    if not by_index:
        return total.view(c, p)
    group, g = model.index_groups(drawn, c, p)
    row = torch.arange(c, device=total.device).repeat_interleave(p) * g + group.to(total.device)
    # summed in float64: a sum of float32 returns cannot overflow there, so a group's mean is
    # finite exactly when all its particles' returns are
    sums = torch.zeros(c * g, dtype=torch.float64, device=total.device)
    return sums.index_add_(0, row, total.double()).div_(p // g).view(c, g)


def _particle_returns(
    task: Task,
    model: DynamicsModel,
    obs: Tensor,
    actions: Tensor,
    num_particles: int,
    propagation: str,
    generator: torch.Generator,
    epistemic_bonus: float,
    bonus_indices: int,
    bonus_kind: str | None,
    terminal_value: Callable[[Tensor], Tensor] | None,
    value_discount: float,
) -> tuple[Tensor, Any]:
    """:func:`rollout_returns` of every particle, ``[C * P]`` in candidate-major order, and the
    index drawn for them under TS-inf (None under TS1 and ``expectation``)."""
    c, h, _ = actions.shape
    p = 1 if propagation == "expectation" else num_particles
    n = c * p
    candidate = torch.arange(c, device=actions.device).repeat_interleave(p)  # [N]
    index, order, drawn = None, None, None
    if propagation == "tsinf":
        drawn = model.sample_index(c, p, generator)
        order, index = model.group(drawn)
        if order is not None:
            candidate = candidate[order]
    acts = actions.transpose(0, 1)[:, candidate]  # [H, N, a]: one contiguous block per step
    state = obs.expand(n, -1)
    total = torch.zeros(n, device=obs.device)
    terminates = task.termination_fn is not never_terminates
    bonus_fn = bonus_measure(bonus_kind)
    alive = torch.ones(n, dtype=torch.bool, device=obs.device) if terminates else None
    for t in range(h):
        act = acts[t]
        x = torch.cat([task.obs_preproc(state), act], dim=-1)
        if propagation == "expectation":
            pred, _ = model.predict_expectation(x)
            if epistemic_bonus:
                k_mean, k_logvar = model.predict_all(x, bonus_indices, generator)
        else:
            if propagation == "ts1":
                index = model.sample_index(c, p, generator)
            if epistemic_bonus:  # one pass for the particles and the K predictions
                mean, logvar, k_mean, k_logvar = model.predict_with_all(
                    x, index, bonus_indices, generator)
            else:
                mean, logvar = model.predict(x, index)
            noise = torch.randn(mean.shape, generator=generator, device=mean.device)
            pred = noise.mul_(torch.exp(0.5 * logvar)).add_(mean)
        next_state = task.obs_postproc(state, pred)
        reward = task.reward_fn(state, act, next_state)
        if epistemic_bonus:
            reward = reward + epistemic_bonus * bonus_fn(k_mean, k_logvar)
        if terminates:
            assert alive is not None  # set above whenever the task terminates
            total += torch.where(alive, reward, torch.zeros_like(reward))
            alive = alive & ~task.termination_fn(state, act, next_state)
        else:
            total += reward
        state = next_state
    if terminal_value is not None:
        tail = value_discount**h * terminal_value(state)
        total += tail if alive is None else torch.where(alive, tail, torch.zeros_like(tail))
    if order is not None:  # back to candidate-major order
        total = torch.empty_like(total).index_copy_(0, order, total)
    return total, drawn


def index_spread_score(index_returns: Tensor, weight: float) -> Tensor:
    """A plan's score over its epistemic indices: ``index_returns [C, G]`` (``R_i``, the mean
    return of the particles carrying index ``i``: :func:`rollout_returns` ``by_index``) ->
    ``[C]`` float64, ``mean_i R_i + weight * std_i R_i``, the population std over the G indices
    (0 for one index). A candidate with a non-finite ``R_i`` (a diverged particle) scores
    ``-inf``, the worst, as the planner's mean counts it."""
    r = index_returns.double()
    score = r.mean(dim=-1) + weight * r.std(dim=-1, unbiased=False)
    finite = torch.isfinite(r).all(dim=-1)
    return torch.where(finite, score, torch.full_like(score, -math.inf))


class MPCPlanner:
    """Replans with CEM every ``replan_every`` steps (every step in PETS); warm-starts from the
    previous plan shifted by the steps executed. ``value`` is the terminal value V
    (``[N, o] -> [N]``) that ``config.terminal_value`` asks for, or None without one."""

    def __init__(
        self,
        task: Task,
        model: DynamicsModel,
        config: PlannerConfig,
        generator: torch.Generator,
        device: torch.device | str = "cpu",
        value: Callable[[Tensor], Tensor] | None = None,
    ) -> None:
        if (value is None) != (config.terminal_value is None):
            raise ValueError("a planner with terminal_value set needs the value V, and only such a one")
        self.task, self.model, self.config, self.generator = task, model, config, generator
        self.value = value
        self.device = torch.device(device)
        self.low, self.high = task.action_bounds(self.device)
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan (start of an episode)."""
        mid = (self.low + self.high) / 2
        self.plan = mid.expand(self.config.horizon, -1).clone()
        self._kept: Tensor | None = None  # iCEM's elites of the last plan, shifted
        self._queued: list[np.ndarray] = []  # actions of the last plan still to execute
        self.last_plan: PlanResult | None = None
        """What the last CEM run returned (its final elites included); None before the first."""

    def cost(self, obs: Tensor, actions: Tensor) -> Tensor:
        """Mean negative predicted return over particles: ``actions [C, H, a]`` -> ``[C]``;
        with ``index_spread_weight`` kappa, the negative :func:`index_spread_score` instead.

        A particle whose return is not finite (NaN, +inf or -inf: a diverged rollout) costs the
        worst, +inf, before the mean, so one such particle makes its candidate the worst rather
        than the best (a +inf return) or missing (NaN). The mean is taken in float64 so that
        large finite costs cannot overflow into an infinite mean."""
        if self.config.index_spread_weight:
            return self._spread_cost(obs, actions)
        returns = rollout_returns(
            self.task, self.model, obs, actions, self.config.num_particles,
            self.config.propagation, self.generator, self.config.epistemic_bonus,
            self.config.bonus_indices, self.config.bonus_kind, self.value,
            self.config.terminal_value.discount if self.config.terminal_value is not None else 1.0,
        )
        costs = worst_if_not_finite(-returns)
        return costs.double().mean(dim=1).to(returns.dtype)

    def _spread_cost(self, obs: Tensor, actions: Tensor) -> Tensor:
        """:meth:`cost` with ``index_spread_weight``: the particles' returns by index
        (TS-infinity), scored by :func:`index_spread_score`, negated."""
        c = self.config
        returns = rollout_returns(
            self.task, self.model, obs, actions, c.num_particles, c.propagation, self.generator,
            c.epistemic_bonus, c.bonus_indices, c.bonus_kind, self.value,
            c.terminal_value.discount if c.terminal_value is not None else 1.0, by_index=True)
        score = index_spread_score(returns, c.index_spread_weight)
        return worst_if_not_finite(-score).to(obs.dtype)

    @torch.inference_mode()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Plan from ``obs [o]`` and return the first action ``[a]`` (or, between replans, the
        next action of the last plan)."""
        if self._queued:
            return self._queued.pop(0)
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        cem = self.config.cem
        result = plan_actions(lambda a: self.cost(o, a), self.plan, self.low, self.high, cem,
                              self.generator, self._kept)
        self.last_plan = result
        plan = result.action_sequence(cem)
        # Warm start: shift the plan by the steps it will execute, pad with the range's middle.
        k = self.config.replan_every
        mid = ((self.low + self.high) / 2).expand(k, -1)
        self.plan = torch.cat([result.mean[k:], mid])
        if cem.kept_count():
            self._kept = shift_kept(result.kept, k, self.plan, self.low, self.high,
                                    self.generator, cem.noise_beta, cem.init_std_scale)
        actions = list(plan[:k].cpu().numpy())
        self._queued = actions[1:]
        return actions[0]
