"""Custom gymnasium environments; importing this module registers them.

Registration uses string entry points, so importing this module loads neither MuJoCo nor the
env classes; they load on the first ``gym.make``.

- ``PETSCartpoleSwingUp-v0``: the PETS paper's cartpole swing-up (200 steps, dt 0.04).
- ``PETSHalfCheetah-v0``: the PETS half-cheetah, obs 18 with the finite-difference forward
  velocity up front (1000 steps, dt 0.05).
- ``PETSReacher3D-v0``: the PETS 7-DOF reacher with a 3-D goal in the state (150 steps, dt 0.02).
- ``PETSPusher-v0``: the PETS 7-DOF pusher, reward on the pre-step state (150 steps, dt 0.04).
"""
from __future__ import annotations

from gymnasium.envs.registration import register, registry

CARTPOLE_SWINGUP_ID = "PETSCartpoleSwingUp-v0"
HALFCHEETAH_ID = "PETSHalfCheetah-v0"
REACHER3D_ID = "PETSReacher3D-v0"
PUSHER_ID = "PETSPusher-v0"

_ENTRY_POINTS: dict[str, tuple[str, int]] = {
    CARTPOLE_SWINGUP_ID: ("pets_torch.envs.cartpole_swingup:CartpoleSwingUpEnv", 200),
    HALFCHEETAH_ID: ("pets_torch.envs.halfcheetah:PETSHalfCheetahEnv", 1000),
    REACHER3D_ID: ("pets_torch.envs.reacher3d:Reacher3DEnv", 150),
    PUSHER_ID: ("pets_torch.envs.pusher:PETSPusherEnv", 150),
}

for _env_id, (_entry_point, _max_steps) in _ENTRY_POINTS.items():
    # Guarded so that re-importing (e.g. after importlib.reload) does not warn or fail.
    if _env_id not in registry:
        register(id=_env_id, entry_point=_entry_point, max_episode_steps=_max_steps)

__all__ = ["CARTPOLE_SWINGUP_ID", "HALFCHEETAH_ID", "PUSHER_ID", "REACHER3D_ID"]
