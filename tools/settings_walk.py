"""The walk a run's settings make through ``runs/`` before the PETS loop starts.

``python -m tools.settings_walk [--to loop|cem] [LAUNCHER FLAGS]`` runs ``python -m
runs.cartpole`` with the flags (default: a tiny fresh run), into a temporary directory whatever
``--out`` says, records every call into a ``runs`` module until the runner calls
``pets_torch.loop.run_pets`` (``--to loop``, the default) or until the first MPC trial's planner
calls CEM (``--to cem``: through the random trial, the first fit and the loop's calls back into
the runner's hooks, which write the trial's row and checkpoint), and prints the walk:

- a *stay* is a stretch of consecutive calls inside one module (a room);
- a *return* is a stay in a room the walk had already left: been in before, and no call in
  it on the stack (a caller going on after its callee is not a return; the settings asking the
  presets for something again, after the presets had answered an earlier question, is);
- a *climb* is a step to a room on a higher floor of ``runs``'s layering (``rundir`` and
  ``argtypes`` 0, ``launch`` 1, ``inspect`` and ``drive`` 2, ``curate`` 3, the commands 9;
  tests/test_layering.py) that no caller on the stack is in: control went back up to a caller,
  which sent it into another room of the upper floor (the runner writing the run directory
  between two calls into the settings). A caller going on with its own work after a call
  down (the settings after argparse has called ``runs.argtypes``) is a return, not a climb.

Nothing is timed; the walk is the same on every machine.
"""
from __future__ import annotations

import argparse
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
    returns: tuple[str, ...] = ()
    """The room of each return, in order."""
    climbs: tuple[tuple[str, str], ...] = ()
    """Each climb as (the room left, the upper room entered)."""

    @property
    def rooms(self) -> int:
        return len(set(self.stays))



class _Arrived(Exception):
    """The runner called the PETS loop: the walk is over."""


STOPS = ("loop", "cem")
"""Where a walk may end: where the runner calls the PETS loop, or where a plan calls CEM."""


def walk(argv: Sequence[str], to: str = "loop") -> Walk:
    """The walk of ``python -m runs.cartpole argv`` up to the loop or CEM (``to``)."""
    import pets_torch.mpc
    from runs.launch import runner
    from runs.launch.launchers import LAUNCHERS

    if to not in STOPS:
        raise ValueError(f"--to {to} is not one of {', '.join(STOPS)}")
    stop = (runner, "run_pets") if to == "loop" else (pets_torch.mpc, "plan_actions")

    def arrive(*args: Any, **kwargs: Any) -> None:
        raise _Arrived

    stays: list[str] = ["runs.cartpole"]  # the command module calls the runner: it comes first
    climbs: list[tuple[str, str]] = []
    returns: list[str] = []
    stack: list[str] = []  # the module of each Python frame entered since tracing began

    def profile(frame: FrameType, event: str, arg: Any) -> None:
        if event == "return":
            if stack:
                stack.pop()
            return
        if event != "call":
            return
        module = frame.f_globals.get("__name__", "")
        if module.startswith("runs.") and stays[-1] != module:
            if module not in stack:
                if floor(module) > floor(stays[-1]):
                    climbs.append((stays[-1], module))
                if module in stays:
                    returns.append(module)
            stays.append(module)
        stack.append(module)

    with patch.object(*stop, arrive):
        sys.setprofile(profile)
        try:
            runner.main(LAUNCHERS["cartpole"], list(argv))
        except _Arrived:
            pass
        finally:
            sys.setprofile(None)
    return Walk(tuple(stays), tuple(returns), tuple(climbs))


def main(argv: Sequence[str] | None = None) -> Walk:
    from runs.launch.settings import without_flag

    p = argparse.ArgumentParser(prog="python -m tools.settings_walk", allow_abbrev=False,
                                description="The walk a run's settings make through runs/; "
                                "every other flag goes to python -m runs.cartpole")
    p.add_argument("--to", choices=STOPS, default="loop",
                   help="where the walk ends: the PETS loop or the first plan's CEM call")
    known, flags = p.parse_known_args(sys.argv[1:] if argv is None else argv)
    to = known.to
    with tempfile.TemporaryDirectory() as out:
        # the run directory, made before the loop is reached, goes into the temporary folder
        # in place of any --out given: the walk leaves nothing behind
        given = flags or ["--trials", "1", "--no-progress", "--no-tensorboard"]
        w = walk([*without_flag(given, "--out"), "--out", out], to)
    print(f"{len(w.stays)} stays in {w.rooms} rooms, {len(w.returns)} returns to a room already "
          f"left, {len(w.climbs)} climbs back up")
    print(" -> ".join(m.removeprefix("runs.") for m in w.stays))
    for room in sorted(set(w.returns)):
        print(f"returns to {room}: {w.returns.count(room)}")
    for a, b in w.climbs:
        print(f"climb: {a} (floor {floor(a)}) -> {b} (floor {floor(b)})")
    return w


if __name__ == "__main__":
    main()
