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
}
