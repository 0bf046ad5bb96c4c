"""The PETS half-cheetah as a gymnasium MuJoCo env (``PETSHalfCheetah-v0``).

The model is gymnasium's own ``half_cheetah.xml`` (loaded from the installed gymnasium package),
stepped with frame skip 5 (dt 0.05). Its deprecated ``settotalmass="14"`` compiler attribute is
applied after compiling instead (``mj_setTotalmass`` + ``mj_setConst``), which gives a
bit-identical model without MuJoCo's deprecation warning, and keeps working once the attribute
is gone. The observation puts the forward velocity measured over the step first::

    obs = [(x_t - x_{t-1}) / dt, qpos[1:] (8), qvel (9)]            # 18, float64

and the reward reads it off the post-step observation, with the clipped action ``a`` and
``c`` the ``action_cost`` of :data:`pets_torch.envs.params.HALFCHEETAH`::

    r = obs[0] - c * sum(a^2)

This is the same forward reward gymnasium's ``HalfCheetah-v5`` pays, but computable from the
observation alone. At reset ``x_{t-1} = x_t``, so ``obs[0] = 0``. Reset noise is
``N(0, 0.001^2)`` on qpos and qvel, drawn from ``self.np_random``. Never terminates.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco import mujoco_env
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.spaces import Box
from numpy.typing import NDArray

from pets_torch.envs.params import HALFCHEETAH

TOTAL_MASS = 14.0
"""half_cheetah.xml's ``settotalmass``."""


def halfcheetah_model() -> mujoco.MjModel:
    """gymnasium's ``half_cheetah.xml``, its total mass set to 14 after compiling."""
    path = Path(mujoco_env.__file__).parent / "assets" / "half_cheetah.xml"
    spec = mujoco.MjSpec.from_file(str(path))
    spec.compiler.settotalmass = -1.0  # off; applied below, as MuJoCo's deprecation advises
    model = spec.compile()
    mujoco.mj_setTotalmass(model, TOTAL_MASS)
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


def halfcheetah_reward(obs: NDArray[np.float64], act: NDArray[np.floating]) -> float:
    """Reward of one transition from the post-step ``obs [18]`` and applied ``act [6]``."""
    a = np.asarray(act, dtype=np.float64)
    return float(obs[0] - HALFCHEETAH.action_cost * np.sum(a**2))


class PETSHalfCheetahEnv(MujocoEnv, utils.EzPickle):
    """Half-cheetah with the velocity observation of PETS; never terminates (TimeLimit cuts it)."""

    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"]}

    def __init__(
        self,
        frame_skip: int = 5,
        reset_noise_scale: float = 0.001,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        utils.EzPickle.__init__(self, frame_skip, reset_noise_scale, render_mode, **kwargs)
        self._reset_noise_scale = reset_noise_scale
        self._prev_x = 0.0
        observation_space = Box(
            low=-np.inf, high=np.inf, shape=(HALFCHEETAH.obs_dim,), dtype=np.float64
        )
        MujocoEnv.__init__(
            self,
            "half_cheetah.xml",  # resolved to gymnasium's bundled asset
            frame_skip,
            observation_space=observation_space,
            render_mode=render_mode,
            default_camera_config={"distance": 4.0},
            **kwargs,
        )
        self.metadata = {**self.metadata, "render_fps": int(np.round(1.0 / self.dt))}

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        model = halfcheetah_model()
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    def step(  # type: ignore[override]  # gymnasium's MujocoEnv.step says float64 rewards
        self, action: NDArray[np.floating]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Apply the clipped action for ``frame_skip`` steps; reward on the result."""
        bound = HALFCHEETAH.action_bound
        act = np.clip(
            np.asarray(action, dtype=np.float64).reshape(HALFCHEETAH.act_dim), -bound, bound
        )
        self._prev_x = float(self.data.qpos[0])
        self.do_simulation(act, self.frame_skip)
        obs = self._get_obs()
        reward = halfcheetah_reward(obs, act)
        if self.render_mode == "human":
            self.render()
        info = {"x_position": float(self.data.qpos[0]), "action_applied": act}
        return obs, reward, False, False, info

    def reset_model(self) -> NDArray[np.float64]:
        """Gaussian noise (std ``reset_noise_scale``) on qpos and qvel, from ``self.np_random``."""
        s = self._reset_noise_scale
        qpos = self.init_qpos + self.np_random.normal(0.0, s, size=self.model.nq)
        qvel = self.init_qvel + self.np_random.normal(0.0, s, size=self.model.nv)
        self.set_state(qpos, qvel)
        self._prev_x = float(self.data.qpos[0])
        return self._get_obs()

    def _get_obs(self) -> NDArray[np.float64]:
        velocity = (float(self.data.qpos[0]) - self._prev_x) / self.dt
        return np.concatenate([[velocity], self.data.qpos[1:], self.data.qvel]).astype(np.float64)
