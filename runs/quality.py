"""``python -m runs.quality``: the command of :mod:`runs.inspect.quality`."""
import sys

from runs.inspect.quality import main

if __name__ == "__main__":
    main(sys.argv[1:])
