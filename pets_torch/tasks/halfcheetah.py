"""Half-cheetah tasks: the PETS version (``halfcheetah``) and gymnasium's ``HalfCheetah-v5``.

Both pay ``forward velocity - 0.1 |a|^2``; they differ in where the velocity comes from.

- ``halfcheetah`` (``PETSHalfCheetah-v0``): obs 18 ``[(x_t - x_{t-1})/dt, qpos[1:], qvel]``, so
  the reward is ``next_obs[0] - c |a|^2`` (``c`` the env's action cost). Model input
  ``[obs[1], sin obs[2], cos obs[2], obs[3:]]`` (the root pitch wraps when the cheetah flips);
  the velocity (dim 0) is predicted absolutely, the rest as deltas.
- ``halfcheetah_gym`` (``HalfCheetah-v5`` made with ``exclude_current_positions_from_observation
  =False``): obs 18 ``[qpos (x first), qvel]``, so the env's forward reward
  ``(x_after - x_before) / dt`` is ``(next_obs[0] - obs[0]) / dt`` exactly. (With the default
  obs 17, x is not observed and ``qvel[0]``, the instantaneous velocity after the step, is not the
  finite difference the env pays.) The model never sees the absolute x: the input is
  ``[obs[1], sin obs[2], cos obs[2], obs[3:]]`` as for PETS, and every dimension, x included, is
  predicted as a delta.
"""
from __future__ import annotations

import torch
from torch import Tensor

# Importing pets_torch.envs.params registers the PETS env ids for gym.make.
from pets_torch.envs.params import HALFCHEETAH
from pets_torch.tasks.task import Task

# HalfCheetah-v5's own settings (gymnasium's half_cheetah_v5.py and half_cheetah.xml); the PETS
# env's are HALFCHEETAH's.
GYM_ACTION_BOUND = 1.0
"""half_cheetah.xml's ctrlrange."""
GYM_ACTION_COST = 0.1
"""HalfCheetah-v5's ``ctrl_cost_weight`` default, charged on the raw action."""
GYM_DT = 0.05
"""HalfCheetah-v5's step: timestep 0.01 (half_cheetah.xml) times its frame skip 5."""


def halfcheetah_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """PETS: ``next_obs[0] - c |a|^2`` on ``next_obs [N, 18]``, ``act [N, 6]`` -> ``[N]``.

    The action is clamped to the env's action bound, as the env clamps it before simulating and
    charging it.
    """
    a = act.clamp(-HALFCHEETAH.action_bound, HALFCHEETAH.action_bound)
    return next_obs[..., 0] - HALFCHEETAH.action_cost * (a**2).sum(dim=-1)


def halfcheetah_gym_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """HalfCheetah-v5: ``(next_obs[0] - obs[0]) / dt - 0.1 |a|^2`` with obs[0] = x -> ``[N]``.

    The env charges the raw (unclipped) action, so this does too.
    """
    return (next_obs[..., 0] - obs[..., 0]) / GYM_DT - GYM_ACTION_COST * (act**2).sum(dim=-1)


def halfcheetah_obs_preproc(obs: Tensor) -> Tensor:
    """``[N, 18] -> [N, 18]``: drop dim 0, put the root pitch (dim 2) on the circle.

    For ``halfcheetah`` dim 0 is the velocity (it is a target, not an input); for
    ``halfcheetah_gym`` it is the absolute x, which the dynamics do not depend on.
    """
    pitch = obs[..., 2:3]
    return torch.cat([obs[..., 1:2], torch.sin(pitch), torch.cos(pitch), obs[..., 3:]], dim=-1)


def halfcheetah_targ_proc(obs: Tensor, next_obs: Tensor) -> Tensor:
    """``[next_obs[0], next_obs[1:] - obs[1:]]``: the velocity absolute, the rest as deltas."""
    return torch.cat([next_obs[..., :1], next_obs[..., 1:] - obs[..., 1:]], dim=-1)


def halfcheetah_obs_postproc(obs: Tensor, pred: Tensor) -> Tensor:
    """Inverse of :func:`halfcheetah_targ_proc`: ``[pred[0], obs[1:] + pred[1:]]``."""
    return torch.cat([pred[..., :1], obs[..., 1:] + pred[..., 1:]], dim=-1)


def halfcheetah_task() -> Task:
    """The PETS half-cheetah: the env's episode length and action box, model input 24, output 18."""
    return Task.for_env(
        "halfcheetah", HALFCHEETAH, halfcheetah_reward,
        obs_preproc=halfcheetah_obs_preproc,
        targ_proc=halfcheetah_targ_proc,
        obs_postproc=halfcheetah_obs_postproc,
    )


def halfcheetah_gym_task() -> Task:
    """HalfCheetah-v5 with x observed: 1000 steps, model input 24, delta targets (18)."""
    return Task(
        name="halfcheetah_gym",
        env_id="HalfCheetah-v5",
        obs_dim=18,
        act_dim=6,
        episode_length=1000,
        action_low=(-GYM_ACTION_BOUND,) * 6,
        action_high=(GYM_ACTION_BOUND,) * 6,
        reward_fn=halfcheetah_gym_reward,
        obs_preproc=halfcheetah_obs_preproc,
        env_kwargs=(("exclude_current_positions_from_observation", False),),
    )
