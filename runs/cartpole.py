"""``python -m runs.cartpole``: PETS on the PETS paper's cartpole swing-up (or gymnasium's
InvertedPendulum-v5 balance task with ``--env inverted_pendulum``)."""
from __future__ import annotations

from runs.cli import main
from runs.launchers import LAUNCHERS

if __name__ == "__main__":
    launcher = LAUNCHERS["cartpole"]
    main(launcher.prog, launcher.envs, launcher.default_env)
