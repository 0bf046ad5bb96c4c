"""``python -m runs.sweep``: the command of :mod:`runs.drive.sweep`."""
import sys

from runs.drive.sweep import main

if __name__ == "__main__":
    sys.exit(main())
