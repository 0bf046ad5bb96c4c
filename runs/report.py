"""``python -m runs.report``: the command of :mod:`runs.curate.report`."""
from runs.curate.report import main

if __name__ == "__main__":
    main()
