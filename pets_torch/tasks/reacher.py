"""Reacher tasks: the PETS 7-DOF ``reacher3d`` and gymnasium's planar ``Reacher-v5``.

- ``reacher3d`` (``PETSReacher3D-v0``): obs 17 ``[7 arm angles, goal xyz, 7 arm velocities]``;
  reward ``-|ee(q) - goal|^2 - 0.01 |a|^2`` on ``next_obs``, with ``ee`` from the torch forward
  kinematics :func:`reacher3d_ee_pos` of the model built in ``pets_torch.envs.reacher3d``.
  Identity preproc, delta targets (as in PETS).
- ``reacher_gym`` (``Reacher-v5``): obs 10 ``[cos q, sin q, target xy, qdot, fingertip - target
  (xy)]``; reward ``-|next_obs[8:10]| - |a|^2``. The env's distance is 3-D but the z part is
  exactly 0 (fingertip and target both sit at z = 0.01), and v5's control weight is 1 (its
  docstring says 0.1; the code's default, which ``gym.make`` uses, is 1). The raw action is
  charged, as the env does.
"""
from __future__ import annotations

import torch
from torch import Tensor

import pets_torch.envs  # noqa: F401  (registers PETSReacher3D-v0 for gym.make)
from pets_torch.envs import REACHER3D_ID
from pets_torch.tasks.task import Task

# reacher3d kinematics. The same numbers build the MuJoCo model in pets_torch.envs.reacher3d
# (the link offsets are those of gymnasium's pusher.xml arm); tests check this FK against the
# model's ``ee`` site.
SHOULDER_POS = (0.0, -0.188, 0.0)
"""World position of the shoulder-pan joint (axis z)."""
SHOULDER_LIFT_OFFSET = 0.1
"""Pan -> lift joint (axis y), along the pan frame's x; the upper-arm roll (axis x) is there too."""
UPPER_ARM_LENGTH = 0.4
"""Lift -> elbow flex (axis y); the forearm roll (axis x) is there too."""
FOREARM_LENGTH = 0.321
"""Elbow -> wrist flex (axis y); the wrist roll (axis x) is there too."""
EE_OFFSET = 0.16828
"""Wrist -> end-effector site, along the wrist-roll axis."""

REACHER3D_ACTION_BOUND = 20.0
REACHER3D_ACTION_COST = 0.01
REACHER_GYM_ACTION_BOUND = 1.0
REACHER_GYM_ACTION_COST = 1.0


def _rotation(axis: str, angle: Tensor) -> Tensor:
    """Right-handed rotation by ``angle [...]`` about a frame axis -> ``[..., 3, 3]``."""
    c, s = torch.cos(angle), torch.sin(angle)
    one, zero = torch.ones_like(angle), torch.zeros_like(angle)
    if axis == "x":
        rows = ((one, zero, zero), (zero, c, -s), (zero, s, c))
    elif axis == "y":
        rows = ((c, zero, s), (zero, one, zero), (-s, zero, c))
    elif axis == "z":
        rows = ((c, -s, zero), (s, c, zero), (zero, zero, one))
    else:
        raise ValueError(f"axis must be x, y or z, got {axis!r}")
    return torch.stack([torch.stack(row, dim=-1) for row in rows], dim=-2)


def reacher3d_ee_pos(q: Tensor) -> Tensor:
    """World position ``[..., 3]`` of the reacher3d end effector for arm angles ``q [..., 7]``.

    Joint order: shoulder pan (z), shoulder lift (y), upper-arm roll (x), elbow flex (y),
    forearm roll (x), wrist flex (y), wrist roll (x). Every link offset lies along its frame's
    x axis, so a roll never moves the point it sits on and the wrist roll drops out.
    """
    base = torch.tensor(SHOULDER_POS, dtype=q.dtype, device=q.device)
    rot = _rotation("z", q[..., 0])
    pos = base + SHOULDER_LIFT_OFFSET * rot[..., :, 0]
    rot = rot @ _rotation("y", q[..., 1]) @ _rotation("x", q[..., 2])
    pos = pos + UPPER_ARM_LENGTH * rot[..., :, 0]
    rot = rot @ _rotation("y", q[..., 3]) @ _rotation("x", q[..., 4])
    pos = pos + FOREARM_LENGTH * rot[..., :, 0]
    rot = rot @ _rotation("y", q[..., 5])
    return pos + EE_OFFSET * rot[..., :, 0]


def reacher3d_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """``-|ee - goal|^2 - 0.01 |a|^2`` on ``next_obs [N, 17]``, ``act [N, 7]`` -> ``[N]``.

    The action is clamped to ``[-20, 20]``, as the env clamps it before simulating and charging it.
    """
    ee = reacher3d_ee_pos(next_obs[..., :7])
    goal = next_obs[..., 7:10]
    a = act.clamp(-REACHER3D_ACTION_BOUND, REACHER3D_ACTION_BOUND)
    return -((ee - goal) ** 2).sum(dim=-1) - REACHER3D_ACTION_COST * (a**2).sum(dim=-1)


def reacher_gym_reward(obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
    """Reacher-v5: ``-|fingertip - target| - |a|^2`` from ``next_obs[8:10]`` -> ``[N]``."""
    dist = torch.linalg.vector_norm(next_obs[..., 8:10], dim=-1)
    return -dist - REACHER_GYM_ACTION_COST * (act**2).sum(dim=-1)


def reacher3d_task() -> Task:
    """The PETS reacher3d: 150 steps, actions in ``[-20, 20]``, identity preproc, delta targets."""
    return Task(
        name="reacher3d",
        env_id=REACHER3D_ID,
        obs_dim=17,
        act_dim=7,
        episode_length=150,
        action_low=(-REACHER3D_ACTION_BOUND,) * 7,
        action_high=(REACHER3D_ACTION_BOUND,) * 7,
        reward_fn=reacher3d_reward,
    )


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
