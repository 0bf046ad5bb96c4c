"""Task bundles by name.

Importing this package is cheap: the env modules only register gymnasium ids (string entry
points), so MuJoCo and the env classes load on the first ``gym.make``.
"""
from __future__ import annotations

from typing import Callable

from pets_torch.tasks.cartpole import cartpole_swingup_task
from pets_torch.tasks.halfcheetah import halfcheetah_gym_task, halfcheetah_task
from pets_torch.tasks.inverted_pendulum import inverted_pendulum_task
from pets_torch.tasks.mountain_car import mountain_car_task
from pets_torch.tasks.pusher import pusher_gym_task, pusher_task
from pets_torch.tasks.reacher import reacher3d_task, reacher_gym_task
from pets_torch.tasks.task import Task

TASKS: dict[str, Callable[[], Task]] = {
    "cartpole": cartpole_swingup_task,
    "inverted_pendulum": inverted_pendulum_task,
    "reacher3d": reacher3d_task,
    "reacher_gym": reacher_gym_task,
    "pusher": pusher_task,
    "pusher_gym": pusher_gym_task,
    "halfcheetah": halfcheetah_task,
    "halfcheetah_gym": halfcheetah_gym_task,
    "mountain_car": mountain_car_task,
}
"""Task factories by the name used on the command line and in run directories.

The ``*_gym`` names are gymnasium's standard versions; the bare names are the PETS paper's
(envs in ``pets_torch.envs``). ``inverted_pendulum`` and ``mountain_car`` are gymnasium's.
"""


def make_task(name: str) -> Task:
    """The task registered as ``name``; ``ValueError`` listing the choices otherwise."""
    try:
        factory = TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; choose from: {', '.join(TASKS)}") from None
    return factory()


__all__ = [
    "TASKS",
    "Task",
    "make_task",
    "cartpole_swingup_task",
    "halfcheetah_gym_task",
    "halfcheetah_task",
    "inverted_pendulum_task",
    "mountain_car_task",
    "pusher_gym_task",
    "pusher_task",
    "reacher3d_task",
    "reacher_gym_task",
]
