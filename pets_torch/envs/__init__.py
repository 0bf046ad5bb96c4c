"""Custom gymnasium environments; importing this module registers them.

Registration uses string entry points, so importing this module loads neither MuJoCo nor the
env classes; they load on the first ``gym.make``. Each env's id, entry point and episode length
are in :mod:`pets_torch.envs.params`, with the constants its task shares:

- ``PETSCartpoleSwingUp-v0``: the PETS paper's cartpole swing-up (dt 0.04).
- ``PETSHalfCheetah-v0``: the PETS half-cheetah, obs 18 with the finite-difference forward
  velocity up front (dt 0.05).
- ``PETSReacher3D-v0``: the PETS 7-DOF reacher with a 3-D goal in the state (dt 0.02).
- ``PETSPusher-v0``: the PETS 7-DOF pusher, reward on the pre-step state (dt 0.04).
- ``PETSMountainCarTV-v0``: gymnasium's continuous mountain car with a noisy TV observed in a
  band of positions (:mod:`pets_torch.envs.mountain_car_tv`; its constants live there, as it
  has no MuJoCo to keep out of the task).
"""
from __future__ import annotations

from gymnasium.envs.registration import register, registry

from pets_torch.envs.params import PETS_ENVS

for _params in PETS_ENVS:
    # Guarded so that re-importing (e.g. after importlib.reload) does not warn or fail.
    if _params.env_id not in registry:
        register(
            id=_params.env_id,
            entry_point=_params.entry_point,
            max_episode_steps=_params.episode_length,
        )

if "PETSMountainCarTV-v0" not in registry:  # numpy only; not a PETS env, so not in PETS_ENVS
    register(id="PETSMountainCarTV-v0",
             entry_point="pets_torch.envs.mountain_car_tv:MountainCarTVEnv",
             max_episode_steps=999)
