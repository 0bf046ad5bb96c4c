"""The launcher command line of each run that compare, sweep and reproduce plan, built in one
place: a finished run is reused when the command line in its tag (``compare_argv.json``)
equals the one built today, so every tool must build the same one for the same run."""
from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from typing import Any

from runs.launch.flags import add_flag, flag_keywords

OWNED_FLAGS = ("--env", "--model", "--seed", "--epistemic-bonus", "--eval-every", "--preset",
               "--trials", "--out", "--threads", "--resume", "--no-progress")
"""Launcher flags that compare and sweep set themselves, from flags of their own; the others
they take as the launchers define them and pass to every run (:func:`add_launcher_flags`);
after ``--`` they are refused, as they would silently override the tool's own."""


def model_label(model: str, bonus: str, bonuses: Sequence[str]) -> str:
    """A run's row in compare's and sweep's tables: the model, with its bonus unless every
    run is plain PETS (``bonuses`` are all the bonuses the tool runs, as typed)."""
    return model if all(not float(b) for b in bonuses) else f"{model} β={bonus}"


def preset_trials(launcher: Any, env: str, model: str, preset: str, flags: Sequence[str]) -> int:
    """The trial count of ``env``'s ``preset`` for ``model`` with ``flags``: what compare and
    sweep run when ``--trials`` is not given, written out so that a run's tag says it."""
    from runs.launch.runner import resolved_settings  # the launchers import torch

    probe = ["--env", env, "--model", model, "--preset", preset, *flags]
    return int(resolved_settings(launcher, probe)["trials"])


def run_argv(env: str, model: str, bonus: str, seed: str, trials: int, preset: str,
             flags: Sequence[str] = (), eval_every: int = 0,
             threads: int | None = None) -> list[str]:
    """One run's launcher flags: the run itself, ``flags`` (further launcher flags, in their
    order), then the bonus, ``--eval-every`` and ``--threads`` where they are not their
    defaults. ``bonus`` and ``seed`` go in as typed. The order is that of the tags of runs
    already on disk: reuse compares flags in any order, yet a tag is written as built."""
    argv = ["--env", env, "--model", model, "--seed", seed, "--preset", preset,
            "--trials", str(trials), *flags]
    if float(bonus):
        argv += ["--epistemic-bonus", bonus]
    if eval_every:
        argv += ["--eval-every", str(eval_every)]
    if threads:
        argv += ["--threads", str(threads)]
    return argv


def _verbatim(check: Callable[[str], Any]) -> Callable[[str], str]:
    """An argparse type: ``text`` checked by ``check`` and kept as typed, because it goes into
    the runs' command lines verbatim (what reuse matches on)."""
    def parse(text: str) -> str:
        check(text)
        return text

    parse.__name__ = getattr(check, "__name__", "value")  # argparse names it in its errors
    return parse


def add_launcher_flags(parser: argparse.ArgumentParser, owned: Sequence[str]) -> tuple[str, ...]:
    """Add every launcher flag but ``owned`` to ``parser`` as the launchers define it
    (:mod:`runs.launch.flags`: the same type, choices and help), its value kept as typed; returns
    their names, for :func:`given_flags`."""
    group = parser.add_argument_group("launcher flags", "passed to every run (defaults: the "
                                      "launchers')")
    # the launchers' own table, so a flag added to them reaches compare and sweep unchanged
    keywords = flag_keywords()
    names = tuple(name for name in keywords if name not in owned)
    for name in names:
        check = keywords[name].get("type")
        add_flag(group, name, **({} if check is None else {"type": _verbatim(check)}))
    return names


def given_flags(args: argparse.Namespace, names: Sequence[str]) -> list[str]:
    """The launcher flags ``names`` given in ``args``, as command-line tokens; one at its
    default is left out, so it launches the same run as a command line without it."""
    defaults = {name: keywords.get("default") for name, keywords in flag_keywords().items()}
    argv: list[str] = []
    for name in names:
        value = getattr(args, name[2:].replace("-", "_"))
        if value is True:
            argv.append(name)
        elif value not in (None, False) and str(value) != str(defaults[name]):
            argv += [name, value]
    return argv


def flag_value(argv: Sequence[str], flag: str) -> str | None:
    """The value given to ``flag`` in ``argv`` (the last one wins, as in argparse)."""
    value = None
    for i, tok in enumerate(argv):
        if tok == flag and i + 1 < len(argv):
            value = argv[i + 1]
        elif tok.startswith(flag + "="):
            value = tok.split("=", 1)[1]
    return value
