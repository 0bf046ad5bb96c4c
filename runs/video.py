"""``python -m runs.video``: the command of :mod:`runs.inspect.video`."""
import sys

from runs.inspect import video


def main() -> None:
    """The command on ``sys.argv``'s flags (also the ``pets-video`` console script). What it
    finds is printed; its return value is dropped, which the console script would take for an
    exit status."""
    video.main(sys.argv[1:])


if __name__ == "__main__":
    main()
