"""Reacher tasks: the PETS 7-DOF ``reacher3d`` and gymnasium's planar ``Reacher-v5``.

- ``reacher3d`` (``PETSReacher3D-v0``): obs 17 ``[7 arm angles, goal xyz, 7 arm velocities]``;
  reward ``-|ee(q) - goal|^2 - c |a|^2`` on ``next_obs`` (``c`` the env's action cost), with
  ``ee`` from the torch forward kinematics :func:`reacher3d_ee_pos` of the arm geometry the env
  builds its model from (:data:`pets_torch.envs.params.REACHER3D`). Identity preproc, delta
  targets (as in PETS).
- ``reacher_gym`` (``Reacher-v5``): obs 10 ``[cos q, sin q, target xy, qdot, fingertip - target
  (xy)]``; reward ``-|next_obs[8:10]| - |a|^2``. The env's distance is 3-D but the z part is
  exactly 0 (fingertip and target both sit at z = 0.01), and v5's control weight is 1 (its
  docstring says 0.1; the code's default, which ``gym.make`` uses, is 1). The raw action is
  charged, as the env does.
"""
from __future__ import annotations

import torch
from torch import Tensor

# Importing pets_torch.envs.params registers the PETS env ids for gym.make.
from pets_torch.envs.params import REACHER3D
from pets_torch.tasks.task import Task

# Reacher-v5's own settings (gymnasium's reacher_v5.py and reacher.xml); the PETS env's are
# REACHER3D's.
REACHER_GYM_ACTION_BOUND = 1.0
"""reacher.xml's ctrlrange."""
REACHER_GYM_ACTION_COST = 1.0
"""Reacher-v5's ``reward_control_weight`` as ``gym.make`` passes it, charged on the raw action."""


def _turn(u: Tensor, v: Tensor, c: Tensor, s: Tensor) -> tuple[Tensor, Tensor]:
    """Two frame axes ``u, v [..., 3]`` after a right-handed turn by ``(cos, sin) [..., 1]`` in
    their plane, about the third axis (``u -> v`` is the positive sense)."""
    return c * u + s * v, c * v - s * u


def reacher3d_ee_pos(q: Tensor) -> Tensor:
    """World position ``[..., 3]`` of the reacher3d end effector for arm angles ``q [..., 7]``.

    Joint order: shoulder pan (z), shoulder lift (y), upper-arm roll (x), elbow flex (y),
    forearm roll (x), wrist flex (y), wrist roll (x). Every link offset lies along its frame's
    x axis, so a roll never moves the point it sits on and the wrist roll drops out.

    The frame is carried as its three axes ``x, y, z`` (the columns of its rotation), and each
    joint turns two of them: a few dozen elementwise operations per step of the planner, where
    building and multiplying 3 x 3 matrices took about a hundred.
    """
    arm = REACHER3D
    c, s = torch.cos(q[..., :6]).unsqueeze(-1), torch.sin(q[..., :6]).unsqueeze(-1)
    zero, one = torch.zeros_like(c[..., 0, :]), torch.ones_like(c[..., 0, :])
    x = torch.cat([c[..., 0, :], s[..., 0, :], zero], dim=-1)  # shoulder pan about world z
    y = torch.cat([-s[..., 0, :], c[..., 0, :], zero], dim=-1)
    z = torch.cat([zero, zero, one], dim=-1)
    base = torch.tensor(arm.shoulder_pos, dtype=q.dtype, device=q.device)
    pos = base + arm.shoulder_lift_offset * x
    z, x = _turn(z, x, c[..., 1, :], s[..., 1, :])  # shoulder lift about y: z -> x positive
    y, z = _turn(y, z, c[..., 2, :], s[..., 2, :])  # upper-arm roll about x
    pos = pos + arm.upper_arm_length * x
    z, x = _turn(z, x, c[..., 3, :], s[..., 3, :])  # elbow flex about y
    y, z = _turn(y, z, c[..., 4, :], s[..., 4, :])  # forearm roll about x
    pos = pos + arm.forearm_length * x
    z, x = _turn(z, x, c[..., 5, :], s[..., 5, :])  # wrist flex about y
    return pos + arm.ee_offset * x


def reacher3d_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """``-|ee - goal|^2 - c |a|^2`` on ``next_obs [N, 17]``, ``act [N, 7]`` -> ``[N]``.

    The action is clamped to the env's action bound, as the env clamps it before simulating and
    charging it.
    """
    ee = reacher3d_ee_pos(next_obs[..., :7])
    goal = next_obs[..., 7:10]
    a = act.clamp(-REACHER3D.action_bound, REACHER3D.action_bound)
    return -((ee - goal) ** 2).sum(dim=-1) - REACHER3D.action_cost * (a**2).sum(dim=-1)


def reacher_gym_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """Reacher-v5: ``-|fingertip - target| - |a|^2`` from ``next_obs[8:10]`` -> ``[N]``."""
    dist = torch.linalg.vector_norm(next_obs[..., 8:10], dim=-1)
    return -dist - REACHER_GYM_ACTION_COST * (act**2).sum(dim=-1)


def reacher3d_task() -> Task:
    """The PETS reacher3d: the env's episode length and action box, identity preproc, delta
    targets."""
    return Task.for_env("reacher3d", REACHER3D, reacher3d_reward)


def reacher_gym_task() -> Task:
    """Reacher-v5: 50 steps, actions in ``[-1, 1]``, identity preproc, delta targets."""
    return Task(
        name="reacher_gym",
        env_id="Reacher-v5",
        obs_dim=10,
        act_dim=2,
        episode_length=50,
        action_low=(-REACHER_GYM_ACTION_BOUND,) * 2,
        action_high=(REACHER_GYM_ACTION_BOUND,) * 2,
        reward_fn=reacher_gym_reward,
    )
