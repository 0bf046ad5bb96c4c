"""Task bundles by name.

Importing this package is cheap: the env modules only register gymnasium ids (string entry
points), so MuJoCo and the env classes load on the first ``gym.make``.
"""
from __future__ import annotations

from typing import Callable

from pets_torch.tasks.cartpole import cartpole_swingup_task
from pets_torch.tasks.inverted_pendulum import inverted_pendulum_task
from pets_torch.tasks.task import Task

TASKS: dict[str, Callable[[], Task]] = {
    "cartpole": cartpole_swingup_task,
    "inverted_pendulum": inverted_pendulum_task,
}
"""Task factories by the name used on the command line and in run directories."""


def make_task(name: str) -> Task:
    """The task registered as ``name``; ``ValueError`` listing the choices otherwise."""
    try:
        factory = TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; choose from: {', '.join(TASKS)}") from None
    return factory()


__all__ = ["TASKS", "Task", "make_task", "cartpole_swingup_task", "inverted_pendulum_task"]
