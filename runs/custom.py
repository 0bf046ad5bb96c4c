"""``python -m runs.custom --env-id ID --reward module:function``: PETS on an env of one's own
(:mod:`runs.launch.custom_launcher` builds its flags and settings)."""
from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import cast

from runs.argtypes import command_name
from runs.launch.custom_launcher import LAUNCHER, PROG, CustomRunSettings
from runs.launch.settings import resolve


def run(argv: Sequence[str] | None = None) -> Path:
    """Parse the flags, check the env and functions, run PETS, write the run directory; returns
    its path. Bad input: one line on stderr and exit code 2, before any trial."""
    settings = cast(CustomRunSettings, resolve(LAUNCHER, argv))  # LAUNCHER's settings= builds one
    if settings.resume is None:
        for line in settings.probe_warnings:
            print(f"{command_name(PROG)}: warning: {line}", file=sys.stderr)
    from runs.launch import runner  # after the checks: their errors come before the heavier imports

    return runner.run(settings, note_unfinished=True)


def main(argv: Sequence[str] | None = None) -> None:
    """:func:`run` without its result (also the ``pets-custom`` console script, whose exit
    status a returned path would turn into 1)."""
    run(argv)


if __name__ == "__main__":
    main()
