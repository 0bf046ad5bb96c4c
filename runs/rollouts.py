"""``python -m runs.rollouts``: the command of :mod:`runs.inspect.rollouts`."""
import sys

from runs.inspect import rollouts


def main() -> None:
    """The command on ``sys.argv``'s flags (also the ``pets-rollouts`` console script). What it
    finds is printed; its return value is dropped, which the console script would take for an
    exit status."""
    rollouts.main(sys.argv[1:])


if __name__ == "__main__":
    main()
