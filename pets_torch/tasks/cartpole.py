"""The PETS cartpole swing-up task (``PETSCartpoleSwingUp-v0``)."""
from __future__ import annotations

import torch
from torch import Tensor

# Importing pets_torch.envs.params registers the PETS env ids for gym.make.
from pets_torch.envs.params import CARTPOLE_SWINGUP
from pets_torch.tasks.task import Task


def cartpole_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """``exp(-|ee - (0, L)|^2 / L^2) - c |a|^2`` on ``next_obs [N, 4]``, ``act [N, 1]`` -> ``[N]``.

    ``ee = (x - L sin theta, -L cos theta)``, with ``L`` and ``c`` the env's pole length and
    action cost. The action is clamped to ``[-b, b]`` (the env's action bound) as the env clamps
    it before simulating and charging it, so the two agree even for out-of-bound actions.
    """
    length, bound = CARTPOLE_SWINGUP.pole_length, CARTPOLE_SWINGUP.action_bound
    x = next_obs[..., 0]
    theta = next_obs[..., 1]
    ee_x = x - length * torch.sin(theta)
    ee_z = -length * torch.cos(theta)
    dist_sq = ee_x**2 + (ee_z - length) ** 2
    a = act.clamp(-bound, bound)
    return torch.exp(-dist_sq / length**2) - CARTPOLE_SWINGUP.action_cost * (a**2).sum(dim=-1)


def cartpole_obs_preproc(obs: Tensor) -> Tensor:
    """``[N, 4] = [x, theta, xdot, thetadot] -> [N, 5] = [sin theta, cos theta, x, xdot, thetadot]``.

    The angle is unbounded (the pole spins), so the model sees it on the circle.
    """
    theta = obs[..., 1:2]
    return torch.cat([torch.sin(theta), torch.cos(theta), obs[..., 0:1], obs[..., 2:]], dim=-1)


def cartpole_swingup_task() -> Task:
    """The swing-up task: the env's episode length and action box, delta targets, model input 6."""
    return Task.for_env(
        "cartpole", CARTPOLE_SWINGUP, cartpole_reward,
        obs_preproc=cartpole_obs_preproc,
    )
