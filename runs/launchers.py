"""The task launchers by module, for tools that drive them (compare, reproduce)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Launcher:
    """A ``python -m runs.<name>`` command line."""

    prog: str
    """How the command is invoked (shown in help and errors)."""
    envs: dict[str, str]
    """Task names it accepts with ``--env``, with a one-line description each."""
    default_env: str
    """The ``--env`` default."""


LAUNCHERS = {
    "cartpole": Launcher(
        "python -m runs.cartpole",
        {
            "cartpole": "the PETS paper's swing-up, MuJoCo model in this repo, 200 steps",
            "inverted_pendulum": "gymnasium InvertedPendulum-v5, balance, terminates",
        },
        "cartpole",
    ),
    "reacher": Launcher(
        "python -m runs.reacher",
        {
            "reacher3d": "the PETS paper's 7-DOF arm reaching a 3-D goal, zero gravity, 150 steps",
            "reacher_gym": "gymnasium Reacher-v5, 2-DOF planar arm, 50 steps",
        },
        "reacher3d",
    ),
    "pusher": Launcher(
        "python -m runs.pusher",
        {
            "pusher": "the PETS paper's pusher: 20-D obs, L1 reward on the pre-step state, 150 steps",
            "pusher_gym": "gymnasium Pusher-v5: 23-D obs, L2 reward after the step, 100 steps",
        },
        "pusher",
    ),
    "halfcheetah": Launcher(
        "python -m runs.halfcheetah",
        {
            "halfcheetah": "the PETS paper's cheetah: velocity-first 18-D obs, 1000 steps",
            "halfcheetah_gym": "gymnasium HalfCheetah-v5 (made with the x position kept in obs "
                               "so the reward is exact), 1000 steps",
        },
        "halfcheetah",
    ),
    "mountain_car": Launcher(
        "python -m runs.mountain_car",
        {"mountain_car": "gymnasium MountainCarContinuous-v0: sparse +100 at the goal, 999 steps"},
        "mountain_car",
    ),
}
"""The PETS-paper variant is each launcher's default: it is the task the published figures
(tests/data) were measured on."""
