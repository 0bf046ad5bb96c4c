"""``python -m runs.bench``: the command of :mod:`runs.inspect.bench`."""
from runs.inspect.bench import main

if __name__ == "__main__":
    main()
