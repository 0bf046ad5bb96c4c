"""Custom gymnasium environments; importing this module registers them.

``PETSCartpoleSwingUp-v0``: the PETS paper's cartpole swing-up (200 steps, dt 0.04).
"""
from __future__ import annotations

from gymnasium.envs.registration import register, registry

CARTPOLE_SWINGUP_ID = "PETSCartpoleSwingUp-v0"

# Guarded so that re-importing (e.g. after importlib.reload) does not warn or fail.
if CARTPOLE_SWINGUP_ID not in registry:
    register(
        id=CARTPOLE_SWINGUP_ID,
        entry_point="pets_torch.envs.cartpole_swingup:CartpoleSwingUpEnv",
        max_episode_steps=200,
    )

__all__ = ["CARTPOLE_SWINGUP_ID"]
