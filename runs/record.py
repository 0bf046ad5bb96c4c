"""``python -m runs.record``: the command of :mod:`runs.curate.record`."""
from runs.curate.record import main

if __name__ == "__main__":
    main()
