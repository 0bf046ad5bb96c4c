"""``python -m runs.rollouts``: the command of :mod:`runs.inspect.rollouts`."""
import sys

from runs.inspect.rollouts import main

if __name__ == "__main__":
    main(sys.argv[1:])
