"""The one planner of compare and sweep: their grid of (task, model, bonus, seed) runs, each
turned into the launcher command line it is given and the settings that command line resolves
to (:func:`plan_runs`), before any run starts; the launcher flags they take and refuse; and the
table and plot over the finished runs (:func:`write_summary`), with one target rule and one
title. compare executes the planned runs in its own process, sweep on Ray; both find a
finished or interrupted run by its settings (:mod:`runs.drive.reuse`)."""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pets_torch.tasks import TASKS, make_task
from runs.argtypes import csv_of, fail, finite_float, nonnegative_int
from runs.drive.summary import plot_curves, summary_values, write_tables
from runs.launch.flags import add_flag, flag_keywords, model_name
from runs.launch.models import MODELS
from runs.launch.owners import launcher_for
from runs.launch.settings import RunSettings, resolve
from runs.rundir.config import IGNORED_SETTINGS
from runs.rundir.published import published_figures

_FIGURES = published_figures()
TARGETS: dict[str, float] = {
    name: float(_FIGURES[name]["return"]) if entry.target_return is None else entry.target_return
    for name, entry in TASKS.items() if entry.target_return is not None or name in _FIGURES}
"""Return that counts as reached, per task, for the ``trials_to_*`` and ``wall_s_to_*`` columns:
the task's own bar (:attr:`pets_torch.tasks.TaskEntry.target_return`), else its published PETS
figure (:func:`runs.rundir.published.published_figures`)."""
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


def add_grid_options(parser: argparse.ArgumentParser) -> None:
    """The options of a :class:`RunGrid` but its tasks, which compare and sweep share, and the
    target return of their tables (:func:`write_summary`)."""
    parser.add_argument("--models", type=csv_of(model_name), default=["ensemble"],
                        help=f"comma-separated, from: {', '.join(MODELS)} (default: ensemble)")
    parser.add_argument("--epistemic-bonus", type=csv_of(finite_float), default=["0"],
                        metavar="BETAS", help="comma-separated BETA values; every model runs "
                        "with each (default: 0)")
    parser.add_argument("--seeds", type=csv_of(nonnegative_int), default=["0", "1", "2"],
                        help="comma-separated (default: 0,1,2)")
    add_flag(parser, "--preset")
    add_flag(parser, "--eval-every")
    add_flag(parser, "--trials", help="MPC trials per run (default: each task's preset's)")
    parser.add_argument("--target", type=finite_float, default=None,
                        help="return counted as reached in the tables (default: per task, "
                        "cartpole 170; none for episodes of another length than the task's)")


def add_launcher_flags(parser: argparse.ArgumentParser,
                       owned: Collection[str] = tuple(OWNED_FLAGS)) -> tuple[str, ...]:
    """Add every launcher flag but ``owned`` to ``parser`` as the launchers define it
    (:mod:`runs.launch.flags`: the same type, choices and help), its value kept as typed, and
    the flags after ``--``; their names are ``launcher_flags``' default, for
    :func:`given_flags`, and returned."""
    parser.add_argument("extra", nargs="*",
                        help="further launcher flags after --, passed to every run")
    group = parser.add_argument_group("launcher flags", "passed to every run (defaults: the "
                                      "launchers')")
    # the launchers' own table, so a flag added to them reaches compare and sweep unchanged
    keywords = flag_keywords()
    names = tuple(name for name in keywords if name not in owned)
    for name in names:
        check = keywords[name].get("type")
        add_flag(group, name, **({} if check is None else {"type": _verbatim(check)}))
    parser.set_defaults(launcher_flags=names)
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


@dataclass(frozen=True)
class RunGrid:
    """What one compare or sweep command asks to run: every task with every model, bonus and
    seed, with the same launcher flags."""

    envs: tuple[str, ...]
    """Task names (a launcher's ``--env`` value, or ``custom``)."""
    models: tuple[str, ...]
    """Dynamics models, from :data:`runs.launch.models.MODELS`."""
    bonuses: tuple[str, ...]
    """``--epistemic-bonus`` values as typed: they go into each run's command line verbatim."""
    seeds: tuple[str, ...]
    """Seeds as typed (non-negative integers)."""
    preset: str
    """A name of :data:`runs.launch.presets.PRESET_NAMES`."""
    trials: int | None
    """MPC trials per run; None takes each task's preset count (written into the command line)."""
    flags: tuple[str, ...] = ()
    """Further launcher flags for every run: those given as the tool's own options, then those
    after ``--``."""
    eval_every: int = 0
    """Every this many trials an evaluation episode planned without the bonus (0: none)."""
    threads: int | None = None
    """torch CPU threads per run; None keeps each model's default."""


@dataclass(frozen=True)
class PlannedRun:
    """One (task, model, bonus, seed) run of a grid, resolved before any run starts."""

    env: str
    """The task name, for the launcher that runs or resumes it."""
    model: str
    bonus: str
    """As typed."""
    seed: str
    """As typed."""
    row: str
    """The run's row in the tables: the model, with the bonus where a grid has several."""
    argv: tuple[str, ...]
    """The launcher flags (:func:`run_argv`); ``--out`` and ``--no-progress`` are added only
    when the run is launched."""
    settings: RunSettings = field(compare=False, repr=False)
    """What ``argv`` resolves to (:func:`runs.launch.settings.resolve`)."""

    @property
    def trials(self) -> int:
        """MPC trials, so a finished run has ``trials + 1`` rows (trial 0 is the random rollout)."""
        return self.settings.preset.trials

    @property
    def config(self) -> dict[str, Any]:
        """The ``config.json`` the run writes; a run on disk with it is this run
        (:func:`runs.drive.reuse.same_run`)."""
        return self.settings.config()

    @property
    def label(self) -> str:
        """The run in one line of progress: task, model, bonus and seed."""
        return f"{self.env} {self.model} β={self.bonus} s{self.seed}"


def grid_from_args(parser: argparse.ArgumentParser, args: argparse.Namespace,
                   envs: Sequence[str], tool: str, threads: int | None,
                   instead: Mapping[str, str] | None = None) -> RunGrid:
    """The grid of a tool's parsed ``args`` (:func:`add_grid_options`, :func:`add_launcher_flags`)
    over ``envs``, with ``threads`` per run; its launcher flags are those given as the tool's
    own options, then those after ``--``. A comma-separated option that lists a value twice, or
    a flag after ``--`` that the tool sets itself (:func:`refuse_owned_flags`), exits 2 with
    one line."""
    lists = {"--envs": envs, "--models": args.models, "--epistemic-bonus": args.epistemic_bonus,
             "--seeds": args.seeds}
    for flag, values in lists.items():
        dup = next((v for v in values if values.count(v) > 1), None)
        if dup is not None:
            parser.error(f"{flag} lists '{dup}' twice")
    refuse_owned_flags(parser, args.extra, tool, instead)
    flags = (*given_flags(args, args.launcher_flags), *args.extra)
    return RunGrid(tuple(envs), tuple(args.models), tuple(args.epistemic_bonus),
                   tuple(args.seeds), args.preset, args.trials, flags, args.eval_every, threads)


def plan_runs(grid: RunGrid, prog: str) -> list[PlannedRun]:
    """Every run of ``grid``, tasks first, then models, bonuses and seeds, each resolved and
    checked: a setting that cannot run exits 2 here with the launcher's one-line error, and
    two runs of equal settings (bonuses ``0.5,0.50``) with ``prog``'s, before any run starts.
    Without ``grid.trials``, each task's preset count for the model is written into the runs'
    command lines. A run's row is its model, with its bonus unless every run is plain PETS."""
    planned = []
    plain = all(not float(b) for b in grid.bonuses)
    for env in grid.envs:
        launcher = launcher_for(env)
        for model in grid.models:
            probe = ["--env", env, "--model", model, "--preset", grid.preset, *grid.flags]
            trials = grid.trials or resolve(launcher, probe).preset.trials
            for bonus in grid.bonuses:
                for seed in grid.seeds:
                    argv = run_argv(env, model, bonus, seed, trials, grid.preset, grid.flags,
                                    grid.eval_every, grid.threads)
                    planned.append(PlannedRun(env, model, bonus, seed,
                                              model if plain else f"{model} β={bonus}",
                                              tuple(argv), resolve(launcher, argv)))
    seen: dict[str, PlannedRun] = {}
    for run in planned:
        key = json.dumps(where_free(run.config), sort_keys=True)
        if key in seen:
            fail(prog, f"{seen[key].label} and {run.label} are the same run (equal settings)")
        seen[key] = run
    return planned


def where_free(config: Mapping[str, Any]) -> dict[str, Any]:
    """``config`` without the settings that say where a run ran
    (:data:`runs.rundir.IGNORED_SETTINGS`)."""
    return {k: v for k, v in config.items() if k not in IGNORED_SETTINGS}


def task_target(env: str, planned: Sequence[PlannedRun]) -> float:
    """The task's target return (:data:`TARGETS`), or infinity (no run reaches it) where the
    task has none (a custom env), or with a note where the runs' episodes are not the task's
    length: a return over other episodes is not comparable with it."""
    target = TARGETS.get(env, float("inf"))
    if target == float("inf"):
        return target
    length = planned[0].settings.task.episode_length if planned else None
    task_length = make_task(env).episode_length
    if length is not None and length != task_length:
        print(f"note: the target return {target:g} is for {task_length}-step episodes; these "
              f"are {length} steps, so no run is scored against it (give --target R)",
              file=sys.stderr)
        return float("inf")
    return target


def write_summary(where: Path, finished: Sequence[tuple[PlannedRun, Path]],
                  target: float | None = None) -> Path:
    """The table (``summary.csv``, ``summary.md``) and learning curves over ``finished``, the
    runs of one task with their directories, in ``where``: a row per :attr:`PlannedRun.row`,
    each over its runs' first ``trials`` (a reused run may have more); ``target`` (None: the
    task's, :func:`task_target`) counts as reached. Returns ``summary.md``'s path."""
    where.mkdir(parents=True, exist_ok=True)
    runs: dict[str, list[Path]] = {}
    trials: dict[str, int] = {}
    for run, run_dir in finished:
        runs.setdefault(run.row, []).append(run_dir)
        trials[run.row] = run.trials
    first = finished[0][0]
    if target is None:
        target = task_target(first.env, [run for run, _ in finished])
    write_tables(where, [summary_values(row, dirs, target, trials[row]) for row, dirs in runs.items()])
    plot_curves(where, runs, f"{first.env} ({first.settings.preset_name} preset)", trials)
    return where / "summary.md"
