"""``python -m runs.reproduce``: the command of :mod:`runs.drive.reproduce`."""
from runs.drive.reproduce import main

if __name__ == "__main__":
    main()
