"""gymnasium's ``MountainCarContinuous-v0``: the sparse-reward test bed (obs 2, action 1).

From gymnasium's ``continuous_mountain_car.py``: the force is the action clipped to ``[-1, 1]``,
but the control cost charges the RAW action; the step terminates when the new position is at
least 0.45 and the new velocity at least 0 (``goal_velocity``), and pays +100 then::

    r = 100 * terminated - 0.1 * a[0]^2

The env tests the goal on its float64 state, then returns it cast to float32, so the torch
termination compares against the smallest value of the observation's dtype that is still
>= 0.45 (exact for every float64 observation; for float32 it differs from the env only for a
float64 position within ~1e-8 of 0.45). Identity preproc, delta targets, 999 steps.
"""
from __future__ import annotations

from functools import lru_cache

import torch
from torch import Tensor

from pets_torch.tasks.task import Task

GOAL_POSITION = 0.45
GOAL_VELOCITY = 0.0
GOAL_BONUS = 100.0
ACTION_COST = 0.1
ACTION_BOUND = 1.0


@lru_cache(maxsize=None)
def _goal_threshold(dtype: torch.dtype) -> float:
    """The smallest ``dtype`` value >= 0.45 (as a Python float, exactly representable in dtype)."""
    goal64 = torch.tensor(GOAL_POSITION, dtype=torch.float64)
    goal = goal64.to(dtype)
    if goal.double() < goal64:
        goal = torch.nextafter(goal, torch.tensor(float("inf"), dtype=dtype))
    return float(goal)


def mountain_car_termination(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """``position >= 0.45 and velocity >= 0`` on ``next_obs [N, 2]`` -> bool ``[N]``."""
    position, velocity = next_obs[..., 0], next_obs[..., 1]
    return (position >= _goal_threshold(next_obs.dtype)) & (velocity >= GOAL_VELOCITY)


def mountain_car_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """``100 * terminated - 0.1 a[0]^2`` with the raw action, as the env computes it -> ``[N]``."""
    done = mountain_car_termination(obs, act, next_obs).to(next_obs.dtype)
    return GOAL_BONUS * done - ACTION_COST * act[..., 0] ** 2


def mountain_car_task() -> Task:
    """MountainCarContinuous-v0: 999 steps, actions in ``[-1, 1]``, terminates at the goal."""
    return Task(
        name="mountain_car",
        env_id="MountainCarContinuous-v0",
        obs_dim=2,
        act_dim=1,
        episode_length=999,
        action_low=(-ACTION_BOUND,),
        action_high=(ACTION_BOUND,),
        reward_fn=mountain_car_reward,
        termination_fn=mountain_car_termination,
    )
