"""``python -m runs.reacher``: PETS on the reacher task (``--env`` picks the variant; see --help)."""
from __future__ import annotations

from runs.launch.launchers import LAUNCHERS
from runs.launch.runner import main

if __name__ == "__main__":
    launcher = LAUNCHERS["reacher"]
    main(launcher.prog, launcher.envs, launcher.default_env)
