"""Pusher tasks: the PETS ``pusher`` and gymnasium's ``Pusher-v5``.

- ``pusher`` (``PETSPusher-v0``): obs 20 ``[qpos[:7], qvel[:7], tip xyz, object xyz]``; the goal
  is fixed at its rest position ``GOAL_POS`` and not observed. The reward is paid on the
  PRE-step state, so it reads ``obs`` (not ``next_obs``)::

      r = -1.25 |obj - goal|_1 - 0.5 |obj - tip|_1 - 0.1 |a|^2

- ``pusher_gym`` (``Pusher-v5``): obs 23 (adds the goal xyz); reward on the POST-step state
  ``-|obj - goal|_2 - 0.5 |obj - tip|_2 - 0.1 |a|^2`` from ``next_obs``, raw action charged.

Both: identity preproc, delta targets.
"""
from __future__ import annotations

import torch
from torch import Tensor

import pets_torch.envs  # noqa: F401  (registers PETSPusher-v0 for gym.make)
from pets_torch.envs import PUSHER_ID
from pets_torch.tasks.task import Task

ACTION_BOUND = 2.0
GOAL_POS = (0.45, -0.05, -0.323)
"""World position of the PETS pusher's goal: gymnasium pusher.xml's goal body with its slide
joints at 0. Nothing moves it (no contact, no gravity, zero velocity); a test checks it
against the env."""
PETS_OBJ_GOAL_WEIGHT = 1.25
PETS_OBJ_TIP_WEIGHT = 0.5
GYM_OBJ_GOAL_WEIGHT = 1.0
GYM_OBJ_TIP_WEIGHT = 0.5
ACTION_COST = 0.1


def pusher_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """PETS pusher reward on the PRE-step ``obs [N, 20]`` and ``act [N, 7]`` -> ``[N]``.

    The action is clamped to ``[-2, 2]``, as the env clamps it before simulating and charging it.
    """
    tip, obj = obs[..., 14:17], obs[..., 17:20]
    goal = torch.tensor(GOAL_POS, dtype=obs.dtype, device=obs.device)
    a = act.clamp(-ACTION_BOUND, ACTION_BOUND)
    return (
        -PETS_OBJ_GOAL_WEIGHT * (obj - goal).abs().sum(dim=-1)
        - PETS_OBJ_TIP_WEIGHT * (obj - tip).abs().sum(dim=-1)
        - ACTION_COST * (a**2).sum(dim=-1)
    )


def pusher_gym_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """Pusher-v5 reward on the POST-step ``next_obs [N, 23]`` and raw ``act [N, 7]`` -> ``[N]``."""
    tip, obj, goal = next_obs[..., 14:17], next_obs[..., 17:20], next_obs[..., 20:23]
    return (
        -GYM_OBJ_GOAL_WEIGHT * torch.linalg.vector_norm(obj - goal, dim=-1)
        - GYM_OBJ_TIP_WEIGHT * torch.linalg.vector_norm(obj - tip, dim=-1)
        - ACTION_COST * (act**2).sum(dim=-1)
    )


def pusher_task() -> Task:
    """The PETS pusher: 150 steps, actions in ``[-2, 2]``, identity preproc, delta targets."""
    return Task(
        name="pusher",
        env_id=PUSHER_ID,
        obs_dim=20,
        act_dim=7,
        episode_length=150,
        action_low=(-ACTION_BOUND,) * 7,
        action_high=(ACTION_BOUND,) * 7,
        reward_fn=pusher_reward,
    )


def pusher_gym_task() -> Task:
    """Pusher-v5: 100 steps, actions in ``[-2, 2]``, identity preproc, delta targets."""
    return Task(
        name="pusher_gym",
        env_id="Pusher-v5",
        obs_dim=23,
        act_dim=7,
        episode_length=100,
        action_low=(-ACTION_BOUND,) * 7,
        action_high=(ACTION_BOUND,) * 7,
        reward_fn=pusher_gym_reward,
    )
