"""``python -m runs.evaluate``: the command of :mod:`runs.inspect.evaluate`."""
import sys

from runs.inspect.evaluate import main

if __name__ == "__main__":
    main(sys.argv[1:])
