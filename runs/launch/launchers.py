"""The task launchers by family (``python -m runs.<family>``), built from the task registry
:data:`pets_torch.tasks.TASKS`, for the launcher modules and the tools that drive them."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pets_torch.tasks import TASKS
from pets_torch.tasks.custom_env import CUSTOM_PREFIX


@dataclass(frozen=True)
class Launcher:
    """A ``python -m runs.<family>`` command line."""

    prog: str
    """How the command is invoked (shown in help and errors)."""
    envs: dict[str, str]
    """Task names it accepts with ``--env``, with a one-line description each."""
    default_env: str
    """The ``--env`` default."""
    parser: Callable[[Launcher], Any] | None = None
    """Builds its flags' parser; None: :func:`runs.launch.flags.launcher_parser` (the task launchers)."""
    settings: Callable[..., Any] | None = None
    """``settings(launcher, flags, argv)``: a parsed fresh-run command line's
    :class:`runs.launch.settings.RunSettings`; None: :func:`runs.launch.settings.from_args`."""
    flags: type | None = None
    """The dataclass its command line parses into; None:
    :class:`runs.launch.flags.LauncherFlags`."""


CUSTOM_PROG = "python -m runs.custom"
"""The command that runs an env of one's own (:mod:`runs.launch.custom_launcher`)."""


def _launchers() -> dict[str, Launcher]:
    """One launcher per task family: its variants, described by their registry summary and
    episode length, and the family's default variant."""
    envs: dict[str, dict[str, str]] = {}
    defaults: dict[str, str] = {}
    for name, entry in TASKS.items():
        steps = entry.factory().episode_length
        envs.setdefault(entry.family, {})[name] = f"{entry.summary}, {steps} steps"
        if entry.family_default:
            defaults[entry.family] = name
    missing = sorted(set(envs) - set(defaults))
    if missing:
        raise ValueError(f"task families without a default variant: {', '.join(missing)}")
    return {family: Launcher(f"python -m runs.{family}", variants, defaults[family])
            for family, variants in envs.items()}


LAUNCHERS: dict[str, Launcher] = _launchers()
"""Launchers by family. Each defaults to the PETS-paper variant where there is one: it is the
task the published figures (runs/data) were measured on."""


def prog_for(task: str) -> str:
    """The command that runs task ``task`` (and continues its runs): its family's launcher, or
    :data:`CUSTOM_PROG` for a custom env's; ValueError listing the tasks otherwise."""
    if task in TASKS:
        return LAUNCHERS[TASKS[task].family].prog
    if task.startswith(CUSTOM_PREFIX):
        return CUSTOM_PROG
    raise ValueError(f"task '{task}' is not one of {', '.join(TASKS)}")
