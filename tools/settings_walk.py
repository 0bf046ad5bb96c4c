"""The walk a run's settings make through ``runs/`` before the PETS loop starts.

``python -m tools.settings_walk [LAUNCHER FLAGS]`` runs ``python -m runs.cartpole`` with the
flags (default: a tiny fresh run into a temporary directory), records every call into a
``runs`` module until the runner calls ``pets_torch.loop.run_pets``, and prints the walk:

- a *stay* is a stretch of consecutive calls inside one module (a room);
- a *return* is a stay in a room the walk had already left;
- a *climb* is a step to a room on a higher floor of ``runs``'s layering (``rundir`` and
  ``argtypes`` 0, ``launch`` 1, ``inspect`` and ``drive`` 2, ``curate`` 3, the commands 9;
  tests/test_layering.py), i.e. back up to a caller's floor to be sent down again.

Nothing is timed; the walk is the same on every machine.
"""
from __future__ import annotations

import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from types import FrameType
from typing import Any
from unittest.mock import patch

FLOORS = {"rundir": 0, "argtypes": 0, "launch": 1, "inspect": 2, "drive": 2, "curate": 3}
"""Floor of each part of ``runs`` (the commands, ``runs/<command>.py``, are above all)."""


def floor(module: str) -> int:
    """The floor of a ``runs`` module."""
    parts = module.split(".")
    return FLOORS.get(parts[1], 9) if len(parts) > 1 else 9


@dataclass(frozen=True)
class Walk:
    """The rooms of a walk in order, one per stay."""

    stays: tuple[str, ...]

    @property
    def rooms(self) -> int:
        return len(set(self.stays))

    @property
    def returns(self) -> int:
        return len(self.stays) - self.rooms

    @property
    def climbs(self) -> list[tuple[str, str]]:
        return [(a, b) for a, b in zip(self.stays, self.stays[1:]) if floor(b) > floor(a)]


class _Arrived(Exception):
    """The runner called the PETS loop: the walk is over."""


def walk(argv: Sequence[str]) -> Walk:
    """The walk of ``python -m runs.cartpole argv`` up to the loop."""
    from runs.launch import runner
    from runs.launch.launchers import LAUNCHERS

    def arrive(*args: Any, **kwargs: Any) -> None:
        raise _Arrived

    stays: list[str] = []

    def profile(frame: FrameType, event: str, arg: Any) -> None:
        if event != "call":
            return
        module = frame.f_globals.get("__name__", "")
        if module.startswith("runs.") and (not stays or stays[-1] != module):
            stays.append(module)

    with patch.object(runner, "run_pets", arrive):
        sys.setprofile(profile)
        try:
            runner.main(LAUNCHERS["cartpole"], list(argv))
        except _Arrived:
            pass
        finally:
            sys.setprofile(None)
    # the command module itself calls the runner: its stay comes first
    return Walk(("runs.cartpole", *stays))


def main(argv: Sequence[str] | None = None) -> Walk:
    flags = list(sys.argv[1:] if argv is None else argv)
    with tempfile.TemporaryDirectory() as out:
        w = walk(flags or ["--trials", "1", "--no-progress", "--no-tensorboard", "--out", out])
    print(f"{len(w.stays)} stays in {w.rooms} rooms, {w.returns} returns to a room already "
          f"left, {len(w.climbs)} climbs back up")
    print(" -> ".join(m.removeprefix("runs.") for m in w.stays))
    for a, b in w.climbs:
        print(f"climb: {a} (floor {floor(a)}) -> {b} (floor {floor(b)})")
    return w


if __name__ == "__main__":
    main()
