"""The PETS pusher as a gymnasium MuJoCo env (``PETSPusher-v0``).

The model is gymnasium's own ``pusher.xml`` (the PR2-style 7-DOF arm, a table and a cylinder
on two slide joints), loaded from the installed gymnasium package and edited at runtime with
``mujoco.MjSpec``:

- the shoulder-pan range is widened to ``[-2.2854, 2.0]``, as in the PETS pusher;
- the object is made pushable again. In pusher.xml it weighs 1.3e-8 kg and its slide joints
  carry the default armature 0.04, so its inertia along x and y is ~0.04. MuJoCo >= 3 sets the
  contact softness from the bodies' own masses (``body_invweight0`` leaves armature out), so
  such a light object is a ghost: the fork passes through it (Gymnasium issue #950, fixed in
  ``pusher_v5.xml`` with a heavier but still very light 7.9e-6 kg cylinder, which the fork
  still sinks ~5 cm into). Here the cylinder weighs 0.04 kg and its slide joints have no
  armature: the same 0.04 inertia and 0.5 damping as before, so unobstructed motion is
  unchanged, but contacts are stiff. The invisible, non-colliding sphere is dropped.

Euler integration at 0.01 s, zero gravity, frame skip 4 (dt 0.04). The action bound, the goal
and the reward's weights are :data:`pets_torch.envs.params.PUSHER`'s.

Observation (20, float64)::

    [qpos[:7], qvel[:7], tip xyz, object xyz]

where the tip is the ``tips_arm`` body (the wrist) and all positions are recomputed from the
current qpos after each step (``mj_kinematics``), so the obs is a function of the state.
The goal is not in the observation: its body is placed at ``goal_pos`` (pusher.xml's rest
position) and its slide joints stay at 0, so it never moves (the env reads it from the model).
The reward is paid on the PRE-step state, i.e. on the observation the action was chosen from,
with the clipped action ``a``::

    r = -obj_goal_weight |obj - goal|_1 - obj_tip_weight |obj - tip|_1 - action_cost sum(a^2)

Reset: arm at rest with velocities ``U(-0.005, 0.005)``; the cylinder's slide joints
``(y, x) = (-0.25, 0.15) + N(0, 0.025^2)``; all noise from ``self.np_random``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import mujoco
import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco import mujoco_env
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.spaces import Box
from numpy.typing import NDArray

from pets_torch.envs.params import PUSHER

CYLINDER_MEAN = (-0.25, 0.15)
CYLINDER_STD = 0.025
ARM_VEL_NOISE = 0.005
SHOULDER_PAN_RANGE = (-2.2854, 2.0)
OBJECT_MASS = 0.04
"""The object's inertia along its slide joints in pusher.xml (all armature), now as mass."""


def gymnasium_asset(name: str) -> str:
    """Path of one of the MuJoCo models bundled with the installed gymnasium."""
    path = Path(mujoco_env.__file__).parent / "assets" / name
    if not path.exists():
        raise FileNotFoundError(f"gymnasium asset {name!r} not found at {path}")
    return str(path)


def pusher_spec() -> mujoco.MjSpec:
    """gymnasium's ``pusher.xml``, PETS shoulder-pan range, a pushable object, explicit options."""
    spec = mujoco.MjSpec.from_file(gymnasium_asset("pusher.xml"))
    # pusher.xml's own goal position, set from PUSHER so the task's reward reads the same goal.
    spec.body("goal").pos = list(PUSHER.goal_pos)
    spec.joint("r_shoulder_pan_joint").range = list(SHOULDER_PAN_RANGE)
    obj = spec.body("object")
    for geom in list(obj.geoms):
        if geom.type == mujoco.mjtGeom.mjGEOM_SPHERE:
            spec.delete(geom)
    (cylinder,) = obj.geoms
    cylinder.mass = OBJECT_MASS
    for joint in obj.joints:
        joint.armature = 0.0
    spec.option.timestep = 0.01
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    for actuator in spec.actuators:
        actuator.ctrlrange = [-PUSHER.action_bound, PUSHER.action_bound]
    return spec


def pusher_reward(
    obs: NDArray[np.float64], act: NDArray[np.floating], goal: NDArray[np.float64]
) -> float:
    """One transition's reward from the PRE-step ``obs [20]``, applied ``act [7]``, ``goal [3]``."""
    tip, obj = obs[14:17], obs[17:20]
    a = np.asarray(act, dtype=np.float64)
    return float(
        -PUSHER.obj_goal_weight * np.abs(obj - goal).sum()
        - PUSHER.obj_tip_weight * np.abs(obj - tip).sum()
        - PUSHER.action_cost * np.sum(a**2)
    )


def _initialize_from_spec(
    env: MujocoEnv, spec: mujoco.MjSpec
) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """What ``MujocoEnv._initialize_simulation`` does, for a model compiled from a spec."""
    model = spec.compile()
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, env.width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, env.height)
    return model, mujoco.MjData(model)


def init_arm_env(env: MujocoEnv, frame_skip: int, obs_dim: int, camera: dict[str, float],
                 render_mode: str | None, kwargs: dict[str, Any]) -> None:
    """The ``__init__`` shared by the envs built on gymnasium's 7-DOF arm (pusher, reacher3d):
    ``MujocoEnv`` over ``pusher.xml``, which their ``_initialize_simulation`` edits into their
    own model, with an unbounded ``[obs_dim]`` observation box."""
    utils.EzPickle.__init__(cast(Any, env), frame_skip, render_mode, **kwargs)  # an EzPickle too
    MujocoEnv.__init__(
        env,
        gymnasium_asset("pusher.xml"),  # MujocoEnv checks it exists; the spec edits it
        frame_skip,
        observation_space=Box(low=-np.inf, high=np.inf, shape=(obs_dim,), dtype=np.float64),
        render_mode=render_mode,
        default_camera_config=camera,
        **kwargs,
    )
    env.metadata = {**env.metadata, "render_fps": int(np.round(1.0 / env.dt))}


class PETSPusherEnv(MujocoEnv, utils.EzPickle):
    """The PETS pusher; never terminates (TimeLimit truncates)."""

    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"]}

    def __init__(
        self, frame_skip: int = 4, render_mode: str | None = None, **kwargs: Any
    ) -> None:
        init_arm_env(self, frame_skip, PUSHER.obs_dim, {"trackbodyid": -1, "distance": 4.0},
                     render_mode, kwargs)

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        return _initialize_from_spec(self, pusher_spec())

    def step(  # type: ignore[override]  # gymnasium's MujocoEnv.step says float64 rewards
        self, action: NDArray[np.floating]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Reward on the current state and clipped action, then simulate ``frame_skip`` steps."""
        bound = PUSHER.action_bound
        act = np.clip(np.asarray(action, dtype=np.float64).reshape(PUSHER.act_dim), -bound, bound)
        reward = pusher_reward(self._get_obs(), act, self.data.body("goal").xpos)
        self.do_simulation(act, self.frame_skip)
        mujoco.mj_kinematics(self.model, self.data)  # positions of the post-step qpos
        obs = self._get_obs()
        if self.render_mode == "human":
            self.render()
        return obs, reward, False, False, {"action_applied": act}

    def reset_model(self) -> NDArray[np.float64]:
        qpos = self.init_qpos.copy()
        qpos[7:9] = np.asarray(CYLINDER_MEAN) + self.np_random.normal(0.0, CYLINDER_STD, size=2)
        qpos[9:11] = 0.0  # goal slide joints: the goal stays at PUSHER.goal_pos
        noise = self.np_random.uniform(-ARM_VEL_NOISE, ARM_VEL_NOISE, size=self.model.nv)
        qvel = self.init_qvel + noise
        qvel[7:] = 0.0
        self.set_state(qpos, qvel)
        return self._get_obs()

    def _get_obs(self) -> NDArray[np.float64]:
        return np.concatenate(
            [
                self.data.qpos[:7],
                self.data.qvel[:7],
                self.data.body("tips_arm").xpos,
                self.data.body("object").xpos,
            ]
        ).astype(np.float64)
