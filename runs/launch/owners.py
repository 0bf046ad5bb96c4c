"""Which command runs a task: a task family's launcher (:data:`runs.launch.launchers.LAUNCHERS`)
or, for an env of one's own, ``python -m runs.custom``'s; what ``--resume`` and the tools that
rebuild a run ask."""
from __future__ import annotations

from pets_torch.tasks import TASKS
from pets_torch.tasks.custom import CUSTOM_PREFIX
from runs.launch.custom import LAUNCHER as CUSTOM_LAUNCHER
from runs.launch.launchers import LAUNCHERS, Launcher


def launcher_for(task: str) -> Launcher:
    """The launcher whose ``--env`` accepts ``task``; ValueError listing the tasks otherwise."""
    for launcher in LAUNCHERS.values():
        if task in launcher.envs:
            return launcher
    if task.startswith(CUSTOM_PREFIX):  # a custom env's run (python -m runs.custom)
        return CUSTOM_LAUNCHER
    raise ValueError(f"task '{task}' is not one of {', '.join(TASKS)}")
