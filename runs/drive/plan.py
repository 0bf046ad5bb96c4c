"""The launcher command line of each run that compare, sweep and reproduce plan, built in one
place, so every tool launches the same run with the same one (a run is found again by its
settings, :mod:`runs.drive.reuse`; its tag ``compare_argv.json`` records the command line)."""
from __future__ import annotations

import argparse
from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any

from runs.launch.flags import add_flag, flag_keywords

OWNED_FLAGS: dict[str, str] = {
    "--env": "use --env",
    "--model": "use --models",
    "--seed": "use --seeds",
    "--epistemic-bonus": "use --epistemic-bonus",
    "--eval-every": "use --eval-every",
    "--preset": "use --preset",
    "--trials": "use --trials",
    "--out": "use --out (the runs go in OUT/runs)",
    "--threads": "use --threads",
    "--resume": "run the same command again: it resumes its interrupted runs itself",
    "--no-progress": "leave it out: the runs never show a progress bar",
}
"""Launcher flags that compare and sweep set themselves for every run, each with what to give
the tool instead (a tool whose own option has another name says so where it refuses them,
:func:`refuse_owned_flags`). The others they take as the launchers define them and pass to
every run (:func:`add_launcher_flags`); after ``--`` these are refused, as they would silently
override the tool's own: the launcher keeps the last value of a flag given twice."""


def owned_flag(token: str) -> str | None:
    """The flag of :data:`OWNED_FLAGS` that the launcher command-line token ``token`` sets, or
    None: the flag itself, ``--flag=value``, or an abbreviation that the launchers' argparse
    expands to it (``--se`` for ``--seed``: a prefix of that flag alone among the flags every
    launcher takes). A prefix of several flags is left to the launcher, which refuses it as
    ambiguous."""
    name = token.split("=", 1)[0]
    if not name.startswith("--") or name == "--":
        return None
    flags = ("--env", *flag_keywords())  # --env's choices are the launcher's, its name is not
    if name in flags:
        return name if name in OWNED_FLAGS else None
    matches = [flag for flag in flags if flag.startswith(name)]
    return matches[0] if len(matches) == 1 and matches[0] in OWNED_FLAGS else None


def refuse_owned_flags(parser: argparse.ArgumentParser, tokens: Sequence[str], tool: str,
                       instead: Mapping[str, str] | None = None) -> None:
    """Exit 2 with one line (``parser.error``) at the first of ``tokens`` (the launcher flags
    after ``--``) that sets a flag of :data:`OWNED_FLAGS`, naming it and what to give ``tool``
    (``the comparison``) instead: :data:`OWNED_FLAGS`' hint, or ``instead``'s for the flags
    whose option the tool names otherwise."""
    hints = {**OWNED_FLAGS, **(instead or {})}
    for token in tokens:
        flag = owned_flag(token)
        if flag is None:
            continue
        name = token.split("=", 1)[0]
        what = "is" if name == flag else f"abbreviates {flag}, which is"
        parser.error(f"'{name}' after -- {what} set by {tool} for every run; {hints[flag]}")


def repeated_value(values: Sequence[str]) -> str | None:
    """The first value that ``values`` (a comma-separated option, as typed) lists twice."""
    return next((v for v in values if values.count(v) > 1), None)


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
    defaults. ``bonus`` and ``seed`` go in as typed. The order is that of the runs already on
    disk (their ``argv.json`` and ``compare_argv.json``): a run planned today is launched with
    the very command line of the same run before."""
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
    the runs' command lines verbatim."""
    def parse(text: str) -> str:
        check(text)
        return text

    parse.__name__ = getattr(check, "__name__", "value")  # argparse names it in its errors
    return parse


def add_launcher_flags(parser: argparse.ArgumentParser,
                       owned: Collection[str]) -> tuple[str, ...]:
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
