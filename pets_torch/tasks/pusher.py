"""Pusher tasks: the PETS ``pusher`` and gymnasium's ``Pusher-v5``.

- ``pusher`` (``PETSPusher-v0``): obs 20 ``[qpos[:7], qvel[:7], tip xyz, object xyz]``; the goal
  is fixed at the env's ``goal_pos`` and not observed. The reward is paid on the PRE-step
  state, so it reads ``obs`` (not ``next_obs``), with the env's weights::

      r = -1.25 |obj - goal|_1 - 0.5 |obj - tip|_1 - 0.1 |a|^2

- ``pusher_gym`` (``Pusher-v5``): obs 23 (adds the goal xyz); reward on the POST-step state
  ``-|obj - goal|_2 - 0.5 |obj - tip|_2 - 0.1 |a|^2`` from ``next_obs``, raw action charged.

Both: identity preproc, delta targets.
"""
from __future__ import annotations

import torch
from torch import Tensor

# Importing pets_torch.envs.params registers the PETS env ids for gym.make.
from pets_torch.envs.params import PUSHER
from pets_torch.tasks.task import Task

# Pusher-v5's own settings (gymnasium's pusher_v5.py defaults and pusher_v5.xml); the PETS
# env's are PUSHER's.
GYM_ACTION_BOUND = 2.0
"""pusher_v5.xml's ctrlrange."""
GYM_OBJ_GOAL_WEIGHT = 1.0
"""The weight of ``|obj - goal|_2`` (``reward_dist_weight``)."""
GYM_OBJ_TIP_WEIGHT = 0.5
"""The weight of ``|obj - tip|_2`` (``reward_near_weight``)."""
GYM_ACTION_COST = 0.1
"""``reward_control_weight``, charged on the raw action."""


def pusher_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """PETS pusher reward on the PRE-step ``obs [N, 20]`` and ``act [N, 7]`` -> ``[N]``.

    The action is clamped to the env's action bound, as the env clamps it before simulating and
    charging it.
    """
    tip, obj = obs[..., 14:17], obs[..., 17:20]
    goal = torch.tensor(PUSHER.goal_pos, dtype=obs.dtype, device=obs.device)
    a = act.clamp(-PUSHER.action_bound, PUSHER.action_bound)
    return (
        -PUSHER.obj_goal_weight * (obj - goal).abs().sum(dim=-1)
        - PUSHER.obj_tip_weight * (obj - tip).abs().sum(dim=-1)
        - PUSHER.action_cost * (a**2).sum(dim=-1)
    )


def pusher_gym_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """Pusher-v5 reward on the POST-step ``next_obs [N, 23]`` and raw ``act [N, 7]`` -> ``[N]``."""
    tip, obj, goal = next_obs[..., 14:17], next_obs[..., 17:20], next_obs[..., 20:23]
    return (
        -GYM_OBJ_GOAL_WEIGHT * torch.linalg.vector_norm(obj - goal, dim=-1)
        - GYM_OBJ_TIP_WEIGHT * torch.linalg.vector_norm(obj - tip, dim=-1)
        - GYM_ACTION_COST * (act**2).sum(dim=-1)
    )


def pusher_task() -> Task:
    """The PETS pusher: the env's episode length and action box, identity preproc, delta targets."""
    return Task.for_env("pusher", PUSHER, pusher_reward)


def pusher_gym_task() -> Task:
    """Pusher-v5: 100 steps, actions in ``[-2, 2]``, identity preproc, delta targets."""
    return Task(
        name="pusher_gym",
        env_id="Pusher-v5",
        obs_dim=23,
        act_dim=7,
        episode_length=100,
        action_low=(-GYM_ACTION_BOUND,) * 7,
        action_high=(GYM_ACTION_BOUND,) * 7,
        reward_fn=pusher_gym_reward,
    )
