"""A terminal value for the planner, learned from the real transitions (docs/design.md
section 11.1).

PETS scores a plan by the rewards inside its horizon only, so a reward further away than H
steps cannot steer it. As in LOOP (Sikchi et al. 2021) and TD-MPC (Hansen et al. 2022), a value
``V(s)`` is added at the horizon's end, ``sum_{t<H} r_t + gamma^H V(s_H)``, and V is fitted to
bootstrapped returns of the buffer: the TD(lambda) return of each transition,

    G_i = r_i + gamma (1 - d_i) [(1 - lambda) V(s'_i) + lambda G_{i+1}]

where the episode goes on after transition i, and ``G_i = r_i + gamma (1 - d_i) V(s'_i)`` at
its last transition (``d_i``: the task's termination; a truncated episode bootstraps). lambda = 1
gives the discounted real return (bootstrapped only at a truncation), lambda = 0 the one-step
target. V is the value of the policies that collected the data, not of the planner that will
use it.

The planner queries V at the learned model's predicted end states, which can lie far from the
data, and maximises over them: an MLP extrapolates without bound there, and the plan chases it.
So V is kept in range (docs/design.md section 11.4): its input is clamped per dimension to the
range of the states it was fitted on, its output clipped to the range of its last targets.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from pets_torch.normalizer import Normalizer
from pets_torch.tasks.task import Task, never_terminates


@dataclass(frozen=True)
class ValueConfig:
    """The terminal value's target and its fit."""

    discount: float = 0.99
    """gamma: discounts the targets, and the value at the horizon's end by ``gamma^H``."""
    lam: float = 0.95
    """lambda of the TD(lambda) targets: 1 is the discounted real return, 0 the one-step
    bootstrap."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of V's MLP (SiLU)."""
    rounds: int = 4
    """Fitted-value rounds per fit: each recomputes the targets with the V of the round before,
    then trains on them; the bootstrap reaches further with each round."""
    steps_per_round: int = 250
    """Adam steps per round."""
    batch_size: int = 256
    """Transitions per Adam step."""
    lr: float = 1e-3
    """Adam's learning rate."""

    def __post_init__(self) -> None:
        if not 0.0 < self.discount <= 1.0:
            raise ValueError(f"value discount {self.discount:g} must be in (0, 1]")
        if not 0.0 <= self.lam <= 1.0:
            raise ValueError(f"value lambda {self.lam:g} must be in [0, 1]")
        if min(self.rounds, self.steps_per_round, self.batch_size, *self.hidden) < 1:
            raise ValueError("value rounds, steps_per_round, batch_size and hidden widths must be >= 1")


def episode_continues(obs: Tensor, next_obs: Tensor) -> Tensor:
    """Whether transition i+1 follows transition i in one episode: ``obs, next_obs [M, o]`` ->
    bool ``[M]`` (the last is False). The buffer keeps no episode boundaries; within an episode
    the next transition starts exactly where this one ended, a reset starts elsewhere."""
    cont = torch.zeros(obs.shape[0], dtype=torch.bool, device=obs.device)
    cont[:-1] = (obs[1:] == next_obs[:-1]).all(dim=-1)
    return cont


def lambda_returns(rewards: Tensor, next_values: Tensor, terminated: Tensor, continues: Tensor,
                   discount: float, lam: float) -> Tensor:
    """TD(lambda) targets ``G [M]`` of M transitions in buffer order (module docstring):
    ``rewards [M]``, ``next_values [M]`` (V(s'_i)), ``terminated [M]`` and ``continues [M]``
    (bool: transition i+1 is the next of the same episode)."""
    r, v = rewards.double().tolist(), next_values.double().tolist()  # a Python loop: lists
    done, cont = terminated.tolist(), continues.tolist()
    out = [0.0] * len(r)
    following = 0.0  # G_{i+1}
    for i in range(len(r) - 1, -1, -1):  # backwards: each target needs the next one
        if done[i]:
            g = r[i]
        elif cont[i]:
            g = r[i] + discount * ((1 - lam) * v[i] + lam * following)
        else:
            g = r[i] + discount * v[i]
        out[i] = following = g
    return torch.tensor(out, dtype=rewards.dtype, device=rewards.device)


class TerminalValue:
    """``V(s)``: an MLP on standardised observations whose output is scaled back to the
    returns' units, fitted by :meth:`fit` to TD(lambda) targets of the buffer. Zero until first
    fitted; each fit goes on from the last one's parameters. ``generator`` draws the initial
    parameters (uniform in +-1/sqrt(fan_in), as torch's default, but from the run's stream).

    Bounded by its data (docs/design.md section 11.4): the observation is clamped to the
    per-dimension range of the states of the last fit (:attr:`obs_low`, :attr:`obs_high`), and
    the output clipped to the range of that fit's last targets (:attr:`low`, :attr:`high`)."""

    def __init__(self, task: Task, config: ValueConfig, generator: torch.Generator,
                 device: torch.device | str = "cpu") -> None:
        self.task, self.config, self.device = task, config, torch.device(device)
        widths = (task.obs_dim, *config.hidden)
        layers: list[nn.Module] = []
        for a, b in zip(widths[:-1], widths[1:]):
            layers += [nn.Linear(a, b), nn.SiLU()]
        self.net = nn.Sequential(*layers, nn.Linear(widths[-1], 1)).to(self.device)
        with torch.no_grad():
            for layer in self.net:
                if isinstance(layer, nn.Linear):
                    bound = 1.0 / layer.in_features ** 0.5
                    for p in (layer.weight, layer.bias):
                        draw = torch.rand(p.shape, generator=generator, device=generator.device)
                        p.copy_(draw.mul_(2).sub_(1).mul_(bound).to(self.device))
        self.inputs = Normalizer(task.obs_dim, self.device)
        self.scale = torch.ones((), device=self.device)  # std of the last round's targets
        self.offset = torch.zeros((), device=self.device)  # their mean
        # obs_low, obs_high [o]: the range of the last fit's states, where inputs are clamped;
        # low, high []: the range of its last targets, where outputs are clipped. Unbounded
        # until the first fit sets them.
        self.obs_low, self.obs_high, self.low, self.high = unbounded(task.obs_dim, self.device)
        self.fitted = False

    def __call__(self, obs: Tensor) -> Tensor:
        """``V(obs [N, o])`` -> ``[N]`` in the returns' units, in ``obs``'s dtype: the MLP at
        ``obs`` clamped to the fitted states' range, clipped to the targets' range."""
        if not self.fitted:
            return obs.new_zeros(obs.shape[0])
        x = self.inputs(obs.float().clamp(self.obs_low, self.obs_high))
        v = self.net(x)[:, 0] * self.scale + self.offset
        return v.clamp(self.low, self.high).to(obs.dtype)

    def targets(self, obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
        """The TD(lambda) targets ``[M]`` of the transitions ``obs [M, o]``, ``act [M, a]``,
        ``next_obs [M, o]`` (in buffer order) under the current V."""
        task, c = self.task, self.config
        rewards = task.reward_fn(obs, act, next_obs)
        terminated = (task.termination_fn(obs, act, next_obs)
                      if task.termination_fn is not never_terminates
                      else torch.zeros_like(rewards, dtype=torch.bool))
        with torch.no_grad():
            next_values = self(next_obs)
        return lambda_returns(rewards, next_values, terminated, episode_continues(obs, next_obs),
                              c.discount, c.lam)

    def fit(self, obs: Tensor, act: Tensor, next_obs: Tensor, generator: torch.Generator) -> float:
        """Fitted-value rounds on every transition so far (buffer order); returns the last
        round's mean squared error in target units squared. Sets V's bounds: the states'
        range from ``obs``, the output's from each round's targets."""
        c = self.config
        self.inputs.fit(obs.float())
        self.obs_low, self.obs_high = obs.float().amin(dim=0), obs.float().amax(dim=0)
        x = self.inputs(obs.float())
        optim = torch.optim.Adam(self.net.parameters(), lr=c.lr)
        loss = torch.zeros(())
        for _ in range(c.rounds):
            g = self.targets(obs, act, next_obs).float()
            self.offset, self.scale = g.mean(), g.std(unbiased=False).clamp_min(1e-6)
            self.low, self.high = g.min(), g.max()
            self.fitted = True
            z = (g - self.offset) / self.scale
            for _ in range(c.steps_per_round):
                rows = torch.randint(x.shape[0], (min(c.batch_size, x.shape[0]),),
                                     generator=generator, device=generator.device).to(x.device)
                loss = (self.net(x[rows])[:, 0] - z[rows]).square().mean()
                optim.zero_grad()
                loss.backward()
                optim.step()
        return loss.item() * float(self.scale) ** 2

    def get_state(self) -> dict[str, Any]:
        """Everything :meth:`set_state` needs (for a checkpoint)."""
        return {"net": {k: v.detach().cpu().clone() for k, v in self.net.state_dict().items()},
                "inputs": self.inputs.state_dict(), "scale": self.scale.cpu(),
                "offset": self.offset.cpu(), "fitted": self.fitted,
                **{name: getattr(self, name).cpu().clone() for name in BOUNDS}}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`. A state saved before V had bounds restores V unbounded,
        the value that run planned with; its next :meth:`fit` sets them."""
        self.net.load_state_dict(state["net"])
        self.inputs.load_state_dict({k: v.to(self.device) for k, v in state["inputs"].items()})
        self.scale, self.offset = state["scale"].to(self.device), state["offset"].to(self.device)
        for name, none in zip(BOUNDS, unbounded(self.task.obs_dim, self.device)):
            saved = state.get(name)
            setattr(self, name, none if saved is None else saved.to(self.device).clone())
        self.fitted = bool(state["fitted"])


BOUNDS = ("obs_low", "obs_high", "low", "high")
"""The :class:`TerminalValue` attributes that bound it, as its checkpoint state names them."""


def unbounded(obs_dim: int, device: torch.device) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """The bounds of a value not fitted yet, in :data:`BOUNDS`' order: ``-inf, +inf`` for the
    states ``[obs_dim]`` each, then for the output ``[]`` each."""
    inf = torch.inf
    return (torch.full((obs_dim,), -inf, device=device), torch.full((obs_dim,), inf, device=device),
            torch.full((), -inf, device=device), torch.full((), inf, device=device))
