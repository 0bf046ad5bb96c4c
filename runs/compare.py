"""``python -m runs.compare``: the command of :mod:`runs.drive.compare`."""
from runs.drive.compare import main

if __name__ == "__main__":
    main()
