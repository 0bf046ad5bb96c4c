"""``python -m runs.convert_checkpoint``: the command of :mod:`runs.inspect.convert_checkpoint`."""
import sys

from runs.inspect import convert_checkpoint


def main() -> None:
    """The command on ``sys.argv``'s flags (also the ``pets-convert-checkpoint`` console script). What it
    finds is printed; its return value is dropped, which the console script would take for an
    exit status."""
    convert_checkpoint.main(sys.argv[1:])


if __name__ == "__main__":
    main()
