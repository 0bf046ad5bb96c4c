"""``python -m runs.halfcheetah``: PETS on the halfcheetah task (``--env`` picks the variant; see --help)."""
from __future__ import annotations

from runs.launch.launchers import LAUNCHERS
from runs.launch.runner import main

if __name__ == "__main__":
    launcher = LAUNCHERS["halfcheetah"]
    main(launcher.prog, launcher.envs, launcher.default_env)
