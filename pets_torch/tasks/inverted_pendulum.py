"""gymnasium's ``InvertedPendulum-v5`` (balance an upright pole; not the PETS swing-up).

The model input is the raw observation (identity preproc): the episode ends once
``|theta| > 0.2``, so the angle never wraps and sin/cos would add nothing.
"""
from __future__ import annotations

import torch
from torch import Tensor

from pets_torch.tasks.task import Task

ANGLE_LIMIT = 0.2


def inverted_pendulum_termination(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """v5's rule on ``next_obs [N, 4]`` -> bool ``[N]``: not all finite, or ``|theta| > 0.2``."""
    not_finite = ~torch.isfinite(next_obs).all(dim=-1)
    return not_finite | (next_obs[..., 1].abs() > ANGLE_LIMIT)


def inverted_pendulum_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """v5's ``int(not terminated)``: 1.0 while balanced, 0.0 on the terminating step, ``[N]``."""
    return (~inverted_pendulum_termination(obs, act, next_obs)).to(next_obs.dtype)


def inverted_pendulum_task() -> Task:
    """InvertedPendulum-v5: obs ``[x, theta, xdot, thetadot]``, actions in ``[-3, 3]``, 1000 steps."""
    return Task(
        name="inverted_pendulum",
        env_id="InvertedPendulum-v5",
        obs_dim=4,
        act_dim=1,
        episode_length=1000,
        action_low=(-3.0,),
        action_high=(3.0,),
        reward_fn=inverted_pendulum_reward,
        termination_fn=inverted_pendulum_termination,
    )
