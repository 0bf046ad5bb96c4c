"""Which command runs a task: a task family's launcher (:data:`runs.launch.launchers.LAUNCHERS`)
or, for an env of one's own, ``python -m runs.custom``'s; what ``--resume`` and the tools that
rebuild a run ask."""
from __future__ import annotations

from runs.launch.custom_launcher import LAUNCHER as CUSTOM_LAUNCHER
from runs.launch.launchers import LAUNCHERS, Launcher, prog_for

ALL_LAUNCHERS: dict[str, Launcher] = {**LAUNCHERS, "custom": CUSTOM_LAUNCHER}
"""Every launcher by its key: the task families' and ``runs.custom``'s, whose one ``--env``
value, ``custom``, stands for the env that ``--env-id`` names."""

ENV_NAMES = tuple(env for launcher in ALL_LAUNCHERS.values() for env in launcher.envs)
"""What the drivers' ``--env``/``--envs`` take: every launcher's ``--env`` values, ``custom``
among them (its env and reward then come after ``--``, as ``--env-id ID --reward M:F``)."""


def launcher_for(task: str) -> Launcher:
    """The launcher whose ``--env`` accepts ``task`` (or that ran a run of task ``task``);
    ValueError listing the tasks otherwise."""
    if task in CUSTOM_LAUNCHER.envs:  # the drivers' ``--env custom``
        return CUSTOM_LAUNCHER
    prog = prog_for(task)  # the one task-to-command map; it raises for an unknown task
    return next(launcher for launcher in ALL_LAUNCHERS.values() if launcher.prog == prog)


def launcher_key(launcher: Launcher) -> str:
    """``launcher``'s key in :data:`ALL_LAUNCHERS` (what a Ray task is given to find it)."""
    return next(k for k, l in ALL_LAUNCHERS.items() if l is launcher)
