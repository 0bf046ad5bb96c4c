"""``python -m runs.cartpole``: PETS on the PETS paper's cartpole swing-up (or gymnasium's
InvertedPendulum-v5 balance task with ``--env inverted_pendulum``)."""
from __future__ import annotations

from runs.launch import runner
from runs.launch.launchers import LAUNCHERS


def main() -> None:
    """The launcher on ``sys.argv``'s flags (also the ``pets-cartpole`` console script)."""
    launcher = LAUNCHERS["cartpole"]
    runner.main(launcher)


if __name__ == "__main__":
    main()
