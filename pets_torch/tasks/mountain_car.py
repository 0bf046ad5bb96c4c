"""gymnasium's ``MountainCarContinuous-v0``: the sparse-reward test bed (obs 2, action 1).

From gymnasium's ``continuous_mountain_car.py``: the force is the action clipped to ``[-1, 1]``,
but the control cost charges the RAW action; the step terminates when the new position is at
least 0.45 and the new velocity at least 0 (``goal_velocity``), and pays +100 then::

    r = 100 * terminated - 0.1 * a[0]^2

The env tests the goal on its float64 state, then returns it cast to float32, so the torch
termination compares against the smallest value of the observation's dtype that is still
>= 0.45 (exact for every float64 observation; for float32 it differs from the env only for a
float64 position within ~1e-8 of 0.45). Identity preproc, delta targets, 999 steps.

``mountain_car_tv`` is the same task with a noisy TV observed third
(:mod:`pets_torch.envs.mountain_car_tv`).
"""
from __future__ import annotations

from dataclasses import replace
from functools import cache

import torch
from torch import Tensor

from pets_torch.envs.mountain_car_tv import ENV_ID as TV_ENV_ID
from pets_torch.envs.mountain_car_tv import EPISODE_LENGTH as TV_EPISODE_LENGTH
from pets_torch.envs.mountain_car_tv import TV_BAND
from pets_torch.tasks.task import Task

GOAL_POSITION = 0.45
GOAL_VELOCITY = 0.0
GOAL_BONUS = 100.0
ACTION_COST = 0.1
ACTION_BOUND = 1.0


@cache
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


def in_tv_band(obs: Tensor) -> Tensor:
    """Whether the car of ``obs [N, o]`` is where the noisy TV shows noise -> bool ``[N]``."""
    low, high = TV_BAND
    return (obs[..., 0] >= low) & (obs[..., 0] <= high)


def _car_only(obs: Tensor) -> Tensor:
    """The model's state input: position and velocity, ``[N, 3] -> [N, 2]``."""
    return obs[..., :2]


def _car_delta_and_frame(obs: Tensor, next_obs: Tensor) -> Tensor:
    """The model's target: the car's change and the TV's next frame itself, ``[N, 3]``."""
    return torch.cat([next_obs[..., :2] - obs[..., :2], next_obs[..., 2:]], dim=-1)


def _car_step_and_frame(obs: Tensor, pred: Tensor) -> Tensor:
    """Inverse of :func:`_car_delta_and_frame`: ``(obs, pred) -> next_obs [N, 3]``."""
    return torch.cat([obs[..., :2] + pred[..., :2], pred[..., 2:]], dim=-1)


def mountain_car_tv_task() -> Task:
    """Mountain car with a noisy TV as third observation (:mod:`pets_torch.envs.mountain_car_tv`):
    the same reward and termination, which read position and velocity only; each trial reports
    the share of its steps taken in the TV's band (``region_fn``).

    The model sees position, velocity and action, and predicts the car's change and the TV's
    next frame. A frame does not depend on the one before, so the TV is no input: its noise is
    then a function of the position alone, which the model can learn from few visits (given the
    frame as input, it ties the noise to a nonzero frame and predicts none on entering the
    band, where the frame is still 0)."""
    return replace(mountain_car_task(), name="mountain_car_tv", env_id=TV_ENV_ID, obs_dim=3,
                   episode_length=TV_EPISODE_LENGTH, region_fn=in_tv_band,
                   obs_preproc=_car_only, targ_proc=_car_delta_and_frame,
                   obs_postproc=_car_step_and_frame)
