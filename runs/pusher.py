"""``python -m runs.pusher``: PETS on the pusher task (``--env`` picks the variant; see --help)."""
from __future__ import annotations

from runs.launch.launchers import LAUNCHERS
from runs.launch.runner import main

if __name__ == "__main__":
    launcher = LAUNCHERS["pusher"]
    main(launcher.prog, launcher.envs, launcher.default_env)
