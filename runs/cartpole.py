"""``python -m runs.cartpole``: PETS on the PETS paper's cartpole swing-up (or gymnasium's
InvertedPendulum-v5 balance task with ``--env inverted_pendulum``)."""
from __future__ import annotations

from runs.launch.launchers import LAUNCHERS
from runs.launch.runner import main

if __name__ == "__main__":
    launcher = LAUNCHERS["cartpole"]
    main(launcher.prog, launcher.envs, launcher.default_env)
