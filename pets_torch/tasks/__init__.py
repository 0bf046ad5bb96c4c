"""Task bundles by name: the registry.

A task is a factory in one of this package's modules, registered by one :class:`TaskEntry` in
``_ENTRIES``. The entry also holds what a command line shows and measures of the task (its
family, a summary, the default variant, the project's own target return), so that those need
no list of their own. The published PETS figures are not here: ``runs/data/published_pets.json``
holds them, and the tools that compare with them read that file.

Importing this package is cheap: the env modules only register gymnasium ids (string entry
points), so MuJoCo and the env classes load on the first ``gym.make``.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pets_torch.tasks import cartpole, halfcheetah, inverted_pendulum, mountain_car, pusher, reacher
from pets_torch.tasks.custom_env import CUSTOM_PREFIX
from pets_torch.tasks.task import Task


@dataclass(frozen=True)
class TaskEntry:
    """One registered task: how to build it, and how it is offered and judged."""

    factory: Callable[[], Task]
    """Builds the task. Cheap (it makes no env), so the registry calls it once for the name."""
    family: str
    """The system this task is a variant of (``cartpole``, ``reacher``, ...); the variants of
    one family share a command line, ``python -m runs.<family> --env <name>``."""
    summary: str
    """One line for ``--help``: what the task is and how it differs from its family's others."""
    family_default: bool = False
    """Whether ``--env`` defaults to it: the PETS paper's variant, the one the published figures
    (``runs/data/published_pets.json``) were measured on, or a family's only task."""
    target_return: float | None = None
    """Episode return that counts as reaching the task, for the trials- and time-to-target
    columns of ``runs.compare``, where the project sets a bar of its own; None: the task's
    published PETS figure where it has one (``runs.compare.TARGETS`` reads it from
    ``runs/data/published_pets.json``), else no bar."""

    @property
    def name(self) -> str:
        """The task's name: its key here, on the command line and in run directories."""
        return self.factory().name


_ENTRIES = (
    TaskEntry(
        cartpole.cartpole_swingup_task, "cartpole",
        "the PETS paper's swing-up, MuJoCo model in this repo",
        family_default=True,
        target_return=170.0,  # the project's bar, below the published figure
    ),
    TaskEntry(
        inverted_pendulum.inverted_pendulum_task, "cartpole",
        "gymnasium InvertedPendulum-v5, balance, terminates",
    ),
    TaskEntry(
        reacher.reacher3d_task, "reacher",
        "the PETS paper's 7-DOF arm reaching a 3-D goal, zero gravity",
        family_default=True,  # no bar of its own: the comparison's target is the published figure
    ),
    TaskEntry(
        reacher.reacher_gym_task, "reacher",
        "gymnasium Reacher-v5, 2-DOF planar arm",
    ),
    TaskEntry(
        pusher.pusher_task, "pusher",
        "the PETS paper's pusher: 20-D obs, L1 reward on the pre-step state",
        family_default=True,  # no bar of its own: the comparison's target is the published figure
    ),
    TaskEntry(
        pusher.pusher_gym_task, "pusher",
        "gymnasium Pusher-v5: 23-D obs, L2 reward after the step",
    ),
    TaskEntry(
        halfcheetah.halfcheetah_task, "halfcheetah",
        "the PETS paper's cheetah: velocity-first 18-D obs",
        family_default=True,  # no bar of its own: the comparison's target is the published figure
    ),
    TaskEntry(
        halfcheetah.halfcheetah_gym_task, "halfcheetah",
        "gymnasium HalfCheetah-v5 (made with the x position kept in obs so the reward is exact)",
    ),
    TaskEntry(
        mountain_car.mountain_car_task, "mountain_car",
        "gymnasium MountainCarContinuous-v0: sparse +100 at the goal",
        family_default=True,
        # Every step costs -0.1 a^2 <= 0, so a return > 0 means the goal's +100 was paid.
        target_return=1.0,
    ),
    TaskEntry(
        mountain_car.mountain_car_tv_task, "mountain_car",
        "mountain car with a noisy TV: a third observation, U(-1, 1) noise at positions "
        "-0.8 to -0.65, 0 elsewhere",
        target_return=1.0,  # as mountain_car: the same reward
    ),
)


def _by_name(entries: tuple[TaskEntry, ...]) -> dict[str, TaskEntry]:
    """``entries`` by task name; ``ValueError`` if two share one, which a dict would hide."""
    by_name: dict[str, TaskEntry] = {}
    for entry in entries:
        name = entry.name
        if name in by_name:
            raise ValueError(f"task {name!r} is registered twice")
        if name.startswith(CUSTOM_PREFIX):  # the tools would take its runs for a custom env's
            raise ValueError(f"task {name!r}: registered names do not start with {CUSTOM_PREFIX!r}")
        by_name[name] = entry
    return by_name


TASKS: dict[str, TaskEntry] = _by_name(_ENTRIES)
"""Registered tasks by name, in registration order.

The ``*_gym`` names are gymnasium's standard versions; the bare names are the PETS paper's
(envs in ``pets_torch.envs``). ``inverted_pendulum`` and ``mountain_car`` are gymnasium's;
``mountain_car_tv`` is gymnasium's mountain car with a noisy TV (``pets_torch.envs``).
"""


def make_task(name: str) -> Task:
    """The task registered as ``name``; ``ValueError`` listing the choices otherwise."""
    try:
        entry = TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; choose from: {', '.join(TASKS)}") from None
    return entry.factory()


__all__ = ["TASKS", "Task", "TaskEntry", "make_task"]
