"""``python -m runs.evaluate``: the command of :mod:`runs.inspect.evaluate`."""
import sys

from runs.inspect import evaluate


def main() -> None:
    """The command on ``sys.argv``'s flags (also the ``pets-evaluate`` console script). What it
    finds is printed; its return value is dropped, which the console script would take for an
    exit status."""
    evaluate.main(sys.argv[1:])


if __name__ == "__main__":
    main()
