"""The PETS 7-DOF reacher (reacher3d) as a gymnasium MuJoCo env (``PETSReacher3D-v0``).

The model is derived at runtime, with ``mujoco.MjSpec``, from the PR2-style 7-DOF arm in
gymnasium's own ``pusher.xml`` (the arm the PETS reacher3d also used):

- the table, the cylinder and the pusher's goal are removed; no geom collides with anything;
- a goal body sits at the world origin on three unlimited, undamped slide joints (x, y, z), so
  the goal part of qpos IS the goal's world position;
- the arm is set to the PETS reacher3d values: damping 10 on shoulder pan/lift and 1 on the
  elbow, upper-arm roll range ``[-3.9, 0.8]``, wrist flex range ``[-2.094, 0]``, forearm and
  wrist roll unlimited, geom density 1000 (MuJoCo's default);
- the shoulder position and the link offsets are set from
  :data:`pets_torch.envs.params.REACHER3D` (the offsets are pusher.xml's own), and an
  end-effector site ``ee`` is added ``ee_offset`` along the wrist-roll axis past the wrist, so
  the task's torch forward kinematics uses exactly the model's geometry;
- RK4 at 0.01 s, zero gravity, frame skip 2 (dt 0.02), motors in ``[-action_bound,
  action_bound]``.

Observation (17, float64)::

    [qpos (7 arm angles, 3 goal xyz), qvel[:7]]

Reward, on the post-step state and the clipped action ``a``, with the ``ee`` site position::

    r = -|ee - goal|^2 - action_cost sum(a^2)

Reset: arm at rest; goal ``(0, 0.25, 0) + N(0, 0.1^2)`` per axis from ``self.np_random``.
"""
from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from numpy.typing import NDArray

from pets_torch.envs.params import REACHER3D
from pets_torch.envs.pets_pusher import _initialize_from_spec, gymnasium_asset, init_arm_env

GOAL_MEAN = (0.0, 0.25, 0.0)
GOAL_STD = 0.1
ARM_JOINTS = (
    "r_shoulder_pan_joint",
    "r_shoulder_lift_joint",
    "r_upper_arm_roll_joint",
    "r_elbow_flex_joint",
    "r_forearm_roll_joint",
    "r_wrist_flex_joint",
    "r_wrist_roll_joint",
)
_DAMPING = {"r_shoulder_pan_joint": 10.0, "r_shoulder_lift_joint": 10.0, "r_elbow_flex_joint": 1.0}
_RANGE = {"r_upper_arm_roll_joint": (-3.9, 0.8), "r_wrist_flex_joint": (-2.094, 0.0)}
_UNLIMITED = ("r_forearm_roll_joint", "r_wrist_roll_joint")
_ARM_DENSITY = 1000.0
_LINK_OFFSETS = {
    "r_shoulder_lift_link": REACHER3D.shoulder_lift_offset,
    "r_elbow_flex_link": REACHER3D.upper_arm_length,
    "r_wrist_flex_link": REACHER3D.forearm_length,
}
"""Arm body -> its offset along its parent body's x axis (pusher.xml's values)."""


def reacher3d_spec() -> mujoco.MjSpec:
    """The reacher3d model: pusher.xml's arm, PETS joint settings, a 3-DOF goal, an ee site."""
    spec = mujoco.MjSpec.from_file(gymnasium_asset("pusher.xml"))
    for name in ("object", "goal"):
        spec.delete(spec.body(name))
    spec.delete(spec.geom("table"))
    spec.body("r_shoulder_pan_link").pos = list(REACHER3D.shoulder_pos)
    for body, offset in _LINK_OFFSETS.items():
        spec.body(body).pos = [offset, 0.0, 0.0]
    for name, damping in _DAMPING.items():
        spec.joint(name).damping = [damping, 0.0, 0.0]
    for name, (low, high) in _RANGE.items():
        spec.joint(name).range = [low, high]
    for name in _UNLIMITED:
        spec.joint(name).limited = mujoco.mjtLimited.mjLIMITED_FALSE
    for geom in spec.geoms:
        geom.density = _ARM_DENSITY
        geom.contype = 0
        geom.conaffinity = 0
    spec.body("r_wrist_roll_link").add_site(
        name="ee", pos=[REACHER3D.ee_offset, 0.0, 0.0], size=[0.01, 0, 0]
    )
    goal = spec.worldbody.add_body(name="goal", pos=[0.0, 0.0, 0.0])
    for axis, label in zip(np.eye(3), "xyz"):
        goal.add_joint(
            name=f"goal_{label}",
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=axis,
            armature=0.0,
            damping=[0.0, 0.0, 0.0],
            limited=mujoco.mjtLimited.mjLIMITED_FALSE,
        )
    goal.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.035, 0, 0], rgba=[0.9, 0.2, 0.2, 1.0],
        contype=0, conaffinity=0,
    )
    spec.option.timestep = 0.01
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    for actuator in spec.actuators:
        actuator.ctrlrange = [-REACHER3D.action_bound, REACHER3D.action_bound]
    return spec


def reacher3d_reward(
    ee: NDArray[np.float64], goal: NDArray[np.float64], act: NDArray[np.floating]
) -> float:
    """``-|ee - goal|^2 - action_cost |a|^2`` for one transition."""
    a = np.asarray(act, dtype=np.float64)
    return float(-np.sum((ee - goal) ** 2) - REACHER3D.action_cost * np.sum(a**2))


class Reacher3DEnv(MujocoEnv, utils.EzPickle):
    """The PETS reacher3d; never terminates (TimeLimit truncates)."""

    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"]}

    def __init__(
        self, frame_skip: int = 2, render_mode: str | None = None, **kwargs: Any
    ) -> None:
        camera = {"trackbodyid": 1, "distance": 2.5, "elevation": -30.0, "azimuth": 270.0}
        init_arm_env(self, frame_skip, REACHER3D.obs_dim, camera, render_mode, kwargs)
        self.goal = np.asarray(GOAL_MEAN, dtype=np.float64)

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        return _initialize_from_spec(self, reacher3d_spec())

    def ee_pos(self) -> NDArray[np.float64]:
        """World position of the ``ee`` site for the current qpos (runs ``mj_kinematics``)."""
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site("ee").xpos.copy()

    def step(  # type: ignore[override]  # gymnasium's MujocoEnv.step says float64 rewards
        self, action: NDArray[np.floating]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Apply the clipped action for ``frame_skip`` steps; reward on the result."""
        bound = REACHER3D.action_bound
        act = np.clip(
            np.asarray(action, dtype=np.float64).reshape(REACHER3D.act_dim), -bound, bound
        )
        self.do_simulation(act, self.frame_skip)
        ee = self.ee_pos()
        obs = self._get_obs()
        reward = reacher3d_reward(ee, obs[7:10], act)
        if self.render_mode == "human":
            self.render()
        return obs, reward, False, False, {"ee_pos": ee, "action_applied": act}

    def reset_model(self) -> NDArray[np.float64]:
        qpos, qvel = self.init_qpos.copy(), self.init_qvel.copy()
        qpos[7:10] = np.asarray(GOAL_MEAN) + self.np_random.normal(0.0, GOAL_STD, size=3)
        qvel[7:10] = 0.0
        self.goal = qpos[7:10].copy()
        self.set_state(qpos, qvel)
        return self._get_obs()

    def _get_obs(self) -> NDArray[np.float64]:
        return np.concatenate([self.data.qpos, self.data.qvel[:7]]).astype(np.float64)
