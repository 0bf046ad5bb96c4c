"""The PETS cartpole swing-up task (``PETSCartpoleSwingUp-v0``)."""
from __future__ import annotations

import torch
from torch import Tensor

import pets_torch.envs  # noqa: F401  (registers PETSCartpoleSwingUp-v0 for gym.make)
from pets_torch.envs import CARTPOLE_SWINGUP_ID
from pets_torch.tasks.task import Task

POLE_LENGTH = 0.6
ACTION_BOUND = 3.0
ACTION_COST = 0.01


def cartpole_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """``exp(-|ee - (0, L)|^2 / L^2) - 0.01 |a|^2`` on ``next_obs [N, 4]``, ``act [N, 1]`` -> ``[N]``.

    ``ee = (x - L sin theta, -L cos theta)``. The action is clamped to ``[-3, 3]`` as the env
    clamps it before simulating and charging it, so the two agree even for out-of-bound actions.
    """
    x = next_obs[..., 0]
    theta = next_obs[..., 1]
    ee_x = x - POLE_LENGTH * torch.sin(theta)
    ee_z = -POLE_LENGTH * torch.cos(theta)
    dist_sq = ee_x**2 + (ee_z - POLE_LENGTH) ** 2
    a = act.clamp(-ACTION_BOUND, ACTION_BOUND)
    return torch.exp(-dist_sq / POLE_LENGTH**2) - ACTION_COST * (a**2).sum(dim=-1)


def cartpole_obs_preproc(obs: Tensor) -> Tensor:
    """``[N, 4] = [x, theta, xdot, thetadot] -> [N, 5] = [sin theta, cos theta, x, xdot, thetadot]``.

    The angle is unbounded (the pole spins), so the model sees it on the circle.
    """
    theta = obs[..., 1:2]
    return torch.cat([torch.sin(theta), torch.cos(theta), obs[..., 0:1], obs[..., 2:]], dim=-1)


def cartpole_swingup_task() -> Task:
    """The swing-up task: 200 steps, actions in ``[-3, 3]``, delta targets, model input 6."""
    return Task(
        name="cartpole",
        env_id=CARTPOLE_SWINGUP_ID,
        obs_dim=4,
        act_dim=1,
        episode_length=200,
        action_low=(-ACTION_BOUND,),
        action_high=(ACTION_BOUND,),
        reward_fn=cartpole_reward,
        obs_preproc=cartpole_obs_preproc,
    )
