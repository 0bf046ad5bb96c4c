"""``python -m runs.quality``: the command of :mod:`runs.inspect.quality`."""
import sys

from runs.inspect import quality


def main() -> None:
    """The command on ``sys.argv``'s flags (also the ``pets-quality`` console script). What it
    finds is printed; its return value is dropped, which the console script would take for an
    exit status."""
    quality.main(sys.argv[1:])


if __name__ == "__main__":
    main()
