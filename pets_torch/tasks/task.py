"""The task bundle: everything the planner and the loop know about an environment."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import torch
from torch import Tensor

if TYPE_CHECKING:
    from pets_torch.envs.params import EnvParams

RewardFn = Callable[[Tensor, Tensor, Tensor], Tensor]
"""``r(obs [N, o], act [N, a], next_obs [N, o]) -> [N]``, vectorised over N."""

TerminationFn = Callable[[Tensor, Tensor, Tensor], Tensor]
"""``done(obs [N, o], act [N, a], next_obs [N, o]) -> bool [N]``."""


def _identity(obs: Tensor) -> Tensor:
    return obs


def _delta(obs: Tensor, next_obs: Tensor) -> Tensor:
    return next_obs - obs


def _add(obs: Tensor, pred: Tensor) -> Tensor:
    return obs + pred


def never_terminates(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """Termination function of tasks with fixed-length episodes."""
    return torch.zeros(next_obs.shape[:-1], dtype=torch.bool, device=next_obs.device)


@dataclass(frozen=True)
class Task:
    """An environment plus the model-side functions PETS needs for it.

    The model sees ``concat(obs_preproc(obs), act)`` and is trained on
    ``targ_proc(obs, next_obs)``; a prediction ``out`` becomes the next observation
    through ``obs_postproc(obs, out)`` (the handful-of-trials convention).
    """

    name: str
    """Short task name used in run directories (e.g. ``cartpole``)."""
    env_id: str
    """The gymnasium id the env is made from."""
    obs_dim: int
    """Observation size o."""
    act_dim: int
    """Action size a."""
    episode_length: int
    """Steps per episode (T in the paper); the env is truncated there."""
    action_low: tuple[float, ...]
    """Lower action bound per dimension."""
    action_high: tuple[float, ...]
    """Upper action bound per dimension."""
    reward_fn: RewardFn
    """Vectorised torch reward, equal to the env's own reward."""
    termination_fn: TerminationFn = never_terminates
    """Vectorised torch termination, equal to the env's ``terminated``."""
    obs_preproc: Callable[[Tensor], Tensor] = _identity
    """``[N, o] -> [N, model_in - a]``: the state part of the model input."""
    targ_proc: Callable[[Tensor, Tensor], Tensor] = _delta
    """``(obs, next_obs) -> [N, model_out]``: the training target (a delta by default)."""
    obs_postproc: Callable[[Tensor, Tensor], Tensor] = _add
    """``(obs, pred) -> next_obs``: inverse of ``targ_proc``."""
    env_kwargs: tuple[tuple[str, Any], ...] = ()
    """Extra keyword arguments for ``gymnasium.make``."""
    region_fn: Callable[[Tensor], Tensor] | None = None
    """``obs [N, o] -> bool [N]``: states of interest whose share of each trial's steps the
    loop reports (``TrialResult.region_share``; the noisy TV's band); None: nothing to count."""

    @classmethod
    def for_env(cls, name: str, env: EnvParams, reward_fn: RewardFn, **fields) -> Task:
        """The task of one of the project's own envs: id, sizes, episode length and action box
        from its ``pets_torch.envs.params`` entry, the rest from ``fields``."""
        return cls(name=name, env_id=env.env_id, obs_dim=env.obs_dim, act_dim=env.act_dim,
                   episode_length=env.episode_length, action_low=env.action_low,
                   action_high=env.action_high, reward_fn=reward_fn, **fields)

    def make_env(self, render_mode: str | None = None) -> gym.Env:
        """A fresh env truncated at ``episode_length`` steps."""
        return gym.make(
            self.env_id,
            max_episode_steps=self.episode_length,
            render_mode=render_mode,
            **dict(self.env_kwargs),
        )

    @property
    def model_in_dim(self) -> int:
        """Size of the model input ``concat(obs_preproc(obs), act)``."""
        probe = torch.zeros(1, self.obs_dim)
        return int(self.obs_preproc(probe).shape[-1]) + self.act_dim

    @property
    def model_out_dim(self) -> int:
        """Size of the model target ``targ_proc(obs, next_obs)``."""
        probe = torch.zeros(1, self.obs_dim)
        return int(self.targ_proc(probe, probe).shape[-1])

    def action_bounds(self, device: torch.device | str = "cpu") -> tuple[Tensor, Tensor]:
        """``(low [a], high [a])`` as float32 tensors on ``device``."""
        low = torch.tensor(self.action_low, dtype=torch.float32, device=device)
        high = torch.tensor(self.action_high, dtype=torch.float32, device=device)
        return low, high
