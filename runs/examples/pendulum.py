"""gymnasium's ``Pendulum-v1`` reward in torch, for batches of transitions.

The env charges the PRE-step state and the action clipped to ``[-2, 2]``::

    r = -(angle_normalize(th)^2 + 0.1 thdot^2 + 0.001 u^2)

with ``obs = [cos th, sin th, thdot]``; ``atan2(sin, cos)`` gives ``th`` already in
``[-pi, pi]``, which is what ``angle_normalize`` does. The episode never terminates (200-step
TimeLimit). Use it as ``--reward runs.examples.pendulum:pendulum_reward``.
"""
from __future__ import annotations

import torch
from torch import Tensor

MAX_TORQUE = 2.0
"""The env's action bound: it clips the torque to ``[-2, 2]`` before charging it."""


def pendulum_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """``obs [N, 3]``, ``act [N, 1]``, ``next_obs [N, 3]`` -> reward ``[N]``, as the env pays it
    for the step from ``obs``."""
    th = torch.atan2(obs[:, 1], obs[:, 0])
    thdot = obs[:, 2]
    u = act[:, 0].clamp(-MAX_TORQUE, MAX_TORQUE)
    return -(th**2 + 0.1 * thdot**2 + 0.001 * u**2)
