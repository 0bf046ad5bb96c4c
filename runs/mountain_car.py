"""``python -m runs.mountain_car``: PETS on the mountain car task (``--env`` picks the variant; see --help)."""
from __future__ import annotations

from runs.launch import runner
from runs.launch.launchers import LAUNCHERS


def main() -> None:
    """The launcher on ``sys.argv``'s flags (also the ``pets-mountain-car`` console script)."""
    launcher = LAUNCHERS["mountain_car"]
    runner.main(launcher)


if __name__ == "__main__":
    main()
