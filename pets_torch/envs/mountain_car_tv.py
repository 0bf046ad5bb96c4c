"""Mountain car with a noisy TV (Burda et al. 2018): the test of an exploration bonus's
indifference to irreducible noise (docs/design.md section 11.3).

gymnasium's ``MountainCarContinuous-v0`` with a third observation, the TV: while the car's
position lies in :data:`TV_BAND`, the TV shows a fresh draw from ``U(-1, 1)`` at every reset and
step; elsewhere it shows 0. Dynamics, reward and termination are the original's and ignore the
TV. The band lies left of the start interval ``[-0.6, -0.4]``, beyond where the car rolls
without pushing, and on the slope where full force can hold the car still (``|cos 3x| <=
0.6``), so an agent that wants to watch can stay there. The TV's draws come from the env's
``np_random``, so a seeded reset fixes the whole episode.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.envs.classic_control.continuous_mountain_car import Continuous_MountainCarEnv

ENV_ID = "PETSMountainCarTV-v0"
"""The gymnasium id :mod:`pets_torch.envs` registers it as."""
EPISODE_LENGTH = 999
"""Steps per episode, as MountainCarContinuous-v0."""
TV_BAND = (-0.8, -0.65)
"""Positions (inclusive) where the TV shows noise."""
TV_RANGE = 1.0
"""The TV shows ``U(-TV_RANGE, TV_RANGE)`` in the band."""


class MountainCarTVEnv(Continuous_MountainCarEnv):
    """``MountainCarContinuous`` whose observation is ``(position, velocity, tv)``, float32."""

    def __init__(self, render_mode: str | None = None, goal_velocity: float = 0) -> None:
        super().__init__(render_mode=render_mode, goal_velocity=goal_velocity)
        base = self.observation_space
        assert isinstance(base, spaces.Box)
        self.observation_space = spaces.Box(np.append(base.low, -TV_RANGE).astype(np.float32),
                                            np.append(base.high, TV_RANGE).astype(np.float32),
                                            dtype=np.float32)

    def _watch(self, obs: np.ndarray) -> np.ndarray:
        """``obs [2]`` with the TV appended: noise in the band, 0 elsewhere."""
        in_band = TV_BAND[0] <= float(obs[0]) <= TV_BAND[1]
        tv = self.np_random.uniform(-TV_RANGE, TV_RANGE) if in_band else 0.0
        return np.append(obs, np.float32(tv)).astype(np.float32)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = super().reset(seed=seed, options=options)
        return self._watch(obs), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = super().step(action)
        return self._watch(obs), float(reward), terminated, truncated, info
