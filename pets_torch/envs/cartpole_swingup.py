"""The PETS cartpole swing-up as a gymnasium MuJoCo env.

Observation ``[x, theta, xdot, thetadot]`` (float64), theta = 0 hanging down. Reward, on the
post-step observation and the clipped action ``a``, with ``L``, ``b`` and ``c`` the
``pole_length``, ``action_bound`` and ``action_cost`` of
:data:`pets_torch.envs.params.CARTPOLE_SWINGUP`::

    ee = (x - L sin theta, -L cos theta)
    r  = exp(-|ee - (0, L)|^2 / L^2) - c * sum(a^2)

The action is clipped to ``[-b, b]`` before simulating, and the clipped action is the one
charged in the reward, so the reward matches what was applied (``Task.reward_fn`` clamps the
same way, so the two agree for any action).
"""
from __future__ import annotations

from importlib import resources
from typing import Any

import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.spaces import Box
from numpy.typing import NDArray

from pets_torch.envs.params import CARTPOLE_SWINGUP


def _xml_path() -> str:
    # Resolved from the installed package so it works from a wheel or a source checkout.
    # a regular package's files() is a pathlib.Path, whose joinpath takes several parts
    return str(resources.files("pets_torch").joinpath("assets", "cartpole_swingup.xml"))  # type: ignore[call-arg]


def cartpole_swingup_reward(obs: NDArray[np.float64], act: NDArray[np.floating]) -> float:
    """Reward of one transition from the post-step ``obs [4]`` and applied ``act [1]``."""
    length = CARTPOLE_SWINGUP.pole_length
    x, theta = float(obs[0]), float(obs[1])
    ee = np.array([x - length * np.sin(theta), -length * np.cos(theta)])
    dist_sq = float(np.sum((ee - np.array([0.0, length])) ** 2))
    a = np.asarray(act, dtype=np.float64)
    return float(np.exp(-dist_sq / length**2) - CARTPOLE_SWINGUP.action_cost * np.sum(a**2))


class CartpoleSwingUpEnv(MujocoEnv, utils.EzPickle):
    """Cartpole swing-up: RK4 at 0.02 s, frame skip 2, never terminates (TimeLimit truncates)."""

    # render_fps is added per instance after init, as gymnasium's v5 envs do, since it depends
    # on frame_skip and MujocoEnv asserts it equals 1 / dt when present.
    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"]}

    def __init__(
        self,
        frame_skip: int = 2,
        reset_noise_scale: float = 0.1,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        utils.EzPickle.__init__(self, frame_skip, reset_noise_scale, render_mode, **kwargs)
        self._reset_noise_scale = reset_noise_scale
        observation_space = Box(
            low=-np.inf, high=np.inf, shape=(CARTPOLE_SWINGUP.obs_dim,), dtype=np.float64
        )
        MujocoEnv.__init__(
            self,
            _xml_path(),
            frame_skip,
            observation_space=observation_space,
            render_mode=render_mode,
            default_camera_config={"trackbodyid": 0, "distance": 4.0},
            **kwargs,
        )
        self.metadata = {**self.metadata, "render_fps": int(np.round(1.0 / self.dt))}

    def step(  # type: ignore[override]  # gymnasium's MujocoEnv.step says float64 rewards
        self, action: NDArray[np.floating]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Apply the clipped action for ``frame_skip`` steps; reward on the result."""
        bound = CARTPOLE_SWINGUP.action_bound
        act = np.clip(
            np.asarray(action, dtype=np.float64).reshape(CARTPOLE_SWINGUP.act_dim), -bound, bound
        )
        self.do_simulation(act, self.frame_skip)
        obs = self._get_obs()
        reward = cartpole_swingup_reward(obs, act)
        if self.render_mode == "human":
            self.render()
        return obs, reward, False, False, {"action_applied": act}

    def reset_model(self) -> NDArray[np.float64]:
        """Gaussian noise (std ``reset_noise_scale``) on qpos and qvel, from ``self.np_random``."""
        s = self._reset_noise_scale
        qpos = self.init_qpos + self.np_random.normal(0.0, s, size=self.model.nq)
        qvel = self.init_qvel + self.np_random.normal(0.0, s, size=self.model.nv)
        self.set_state(qpos, qvel)
        return self._get_obs()

    def _get_obs(self) -> NDArray[np.float64]:
        return np.concatenate([self.data.qpos, self.data.qvel]).astype(np.float64).ravel()
