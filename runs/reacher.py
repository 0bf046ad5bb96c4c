"""``python -m runs.reacher``: PETS on the reacher task (``--env`` picks the variant; see --help)."""
from __future__ import annotations

from runs.launch import runner
from runs.launch.launchers import LAUNCHERS


def main() -> None:
    """The launcher on ``sys.argv``'s flags (also the ``pets-reacher`` console script)."""
    launcher = LAUNCHERS["reacher"]
    runner.main(launcher)


if __name__ == "__main__":
    main()
