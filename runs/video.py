"""``python -m runs.video``: the command of :mod:`runs.inspect.video`."""
from runs.inspect.video import main

if __name__ == "__main__":
    main()
