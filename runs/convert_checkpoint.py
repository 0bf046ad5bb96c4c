"""``python -m runs.convert_checkpoint``: the command of :mod:`runs.inspect.convert_checkpoint`."""
import sys

from runs.inspect.convert_checkpoint import main

if __name__ == "__main__":
    main(sys.argv[1:])
