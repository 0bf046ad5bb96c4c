"""``python -m runs.compare``: run models over seeds and tabulate and plot their learning.

Writes ``summary.csv`` (mean, std, min, max and n over seeds per column), ``summary.md`` (mean
and min-max) and ``learning_curves.png`` (mean and min-max band over seeds per model) under
``--out``, by default ``results/compare-<env>-<hash of the resolved settings>``. Each (model,
bonus, seed) run lives in ``--out/runs``: a finished run with the same settings is reused, an
interrupted one resumed from its checkpoint. The launchers' flags (``--population``,
``--horizon``, ...) go to every run.
"""
from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from pets_torch.loop import TrialResult
from pets_torch.tasks import TASKS
from runs.argtypes import CleanParser, csv_of, finite_float, nonnegative_int
from runs.drive.plan import add_launcher_flags, given_flags, run_argv
from runs.drive.summary import plot_curves, summary_values, write_tables
from runs.launch import runner
from runs.launch.flags import add_flag, model_name
from runs.launch.models import MODELS
from runs.launch.owners import launcher_for
from runs.launch.settings import RunSettings, fail, resolve
from runs.rundir import (
    ARGV,
    CHECKPOINT,
    CONFIG,
    IGNORED_SETTINGS,
    TRIALS,
    RunFileError,
    read_argv,
    read_json,
    read_trials,
    upgrade_config,
)

TARGETS: dict[str, float] = {name: entry.target_return for name, entry in TASKS.items()
                             if entry.target_return is not None}
"""Return that counts as reached, per task, for the ``trials_to_*`` and ``wall_s_to_*`` columns
(:attr:`pets_torch.tasks.TaskEntry.target_return`)."""
TAG = "compare_argv.json"
"""A run's command line as compare built it, in its directory; what reuse matches on."""
COMPARE_RECORD = "compare.json"
"""``--out/compare.json``: the comparison's own command line, rewritten at every start."""
OWNED_FLAGS = ("--env", "--model", "--seed", "--epistemic-bonus", "--eval-every", "--preset",
               "--trials", "--out", "--threads", "--resume", "--no-progress")
"""Launcher flags the comparison sets itself, from flags of its own; the others it takes as
the launchers define them and passes to every run
(:func:`runs.drive.plan.add_launcher_flags`)."""


@dataclass(frozen=True)
class PlannedRun:
    """One (model, bonus, seed) run of a comparison, resolved before any run starts."""

    label: str
    """The model's row in the table (with the bonus when several are compared)."""
    argv: tuple[str, ...]
    """The launcher flags, as written to ``compare_argv.json`` (without ``--out``)."""
    trials: int
    """MPC trials; a finished run has ``trials + 1`` rows."""
    settings: RunSettings
    """The resolved settings, ``--out`` and ``--no-progress`` included."""
    env: str
    """The task name, for the launcher that resumes the run."""

    @property
    def config(self) -> dict[str, Any]:
        """The ``config.json`` a reusable run must have."""
        return self.settings.config()


def canonical_argv(argv: Sequence[str]) -> tuple[tuple[str, ...], ...]:
    """``argv`` as its flags with their values, sorted by flag: two command lines that differ
    only in the order of their flags (``--seed 1 --trials 5`` and ``--trials 5 --seed 1``, or
    ``--trials=5``) launch the same run. A repeated flag keeps its order (the last one wins)."""
    items: list[list[str]] = []
    for tok in argv:
        if tok.startswith("--"):
            items.append(tok.split("=", 1))
        elif items:
            items[-1].append(tok)
        else:  # a positional value before any flag
            items.append([tok])
    return tuple(sorted((tuple(i) for i in items), key=lambda item: item[0]))


def find_finished_run(runs_dir: Path, argv: Sequence[str], trials: int, settings: dict) -> Path | None:
    """A run in ``runs_dir`` launched with ``argv`` (flags in any order) whose trials all
    finished and whose ``config.json`` equals ``settings`` (a preset may have changed since)."""
    if not runs_dir.is_dir():
        return None
    wanted = canonical_argv(argv)
    for run in sorted(runs_dir.iterdir()):
        meta, trials_csv, config = run / TAG, run / TRIALS, run / CONFIG
        if not (meta.is_file() and trials_csv.is_file()):
            continue
        try:  # read as data; a tag or config that is not what compare writes is not a match
            if canonical_argv(read_argv(meta)) != wanted or upgrade_config(read_json(config)) != settings:
                continue
        except RunFileError:
            continue
        if len(read_trials(trials_csv)) >= trials + 1:
            return run
    return None


def tagged_runs(runs_dir: Path) -> dict[tuple, list[Path]]:
    """Run directories in ``runs_dir`` by the command line in their tag
    (:func:`canonical_argv`: flag order does not matter)."""
    found: dict[tuple, list[Path]] = {}
    if not runs_dir.is_dir():
        return found
    for run in sorted(runs_dir.iterdir()):
        try:
            argv = canonical_argv(read_argv(run / TAG))
        except ValueError:  # not a tagged run, or its tag is being written
            continue
        found.setdefault(argv, []).append(run)
    return found


def trial_rows(run: Path) -> list[dict[str, str]]:
    """The rows of ``run``'s ``trials.csv``; none while it is missing or being written."""
    try:
        return read_trials(run / TRIALS)
    except (OSError, ValueError):
        return []


def find_resumable_run(runs_dir: Path, argv: Sequence[str], settings: dict) -> Path | None:
    """An unfinished run made with ``argv`` and ``settings`` that has a checkpoint to continue
    from; the one furthest along if there are several."""
    best, best_rows = None, -1
    for run in tagged_runs(runs_dir).get(canonical_argv(argv), []):
        if not ((run / CHECKPOINT).is_file() and (run / ARGV).is_file()):
            continue  # killed before its first checkpoint: nothing to continue
        try:
            if upgrade_config(read_json(run / CONFIG)) != settings:
                continue
        except RunFileError:
            continue
        rows = len(trial_rows(run))
        if rows > best_rows:
            best, best_rows = run, rows
    return best


def remove_stale_starts(runs_dir: Path, argv: Sequence[str]) -> list[Path]:
    """Delete the directories of starts of ``argv`` killed before their first checkpoint (they
    hold nothing a restart could continue, and would leave the fresh start a suffixed name);
    returns what was deleted. Only tagged directories without ``checkpoint.pt`` qualify."""
    stale = [run for run in tagged_runs(runs_dir).get(canonical_argv(argv), [])
             if not (run / CHECKPOINT).exists()]
    for run in stale:
        shutil.rmtree(run, ignore_errors=True)
    return stale


def build_parser() -> CleanParser:
    """The comparison's flags; those it passes to the runs are typed as the launchers type them."""
    p = CleanParser(prog="python -m runs.compare", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="cartpole", choices=tuple(TASKS),
                   help="task name (default: %(default)s)")
    p.add_argument("--models", type=csv_of(model_name), default=["ensemble"],
                   help=f"comma-separated, from: {', '.join(MODELS)} (default: ensemble)")
    p.add_argument("--seeds", type=csv_of(nonnegative_int), default=["0", "1", "2"],
                   help="comma-separated (default: 0,1,2)")
    p.add_argument("--epistemic-bonus", type=csv_of(finite_float), default=["0"],
                   help="comma-separated BETA values; each model runs with each (default: 0)")
    add_flag(p, "--eval-every")
    add_flag(p, "--preset")
    add_flag(p, "--trials", default=15, help="MPC trials per run (default: %(default)s)")
    p.add_argument("--target", type=finite_float, default=None,
                   help="return counted as reached (default: per task, cartpole 170)")
    p.add_argument("--out", type=Path, default=None,
                   help="where the tables, the plot and runs/ go (default: results/compare-ENV-"
                   "HASH, HASH from every run's resolved settings: another comparison gets "
                   "another directory, the same one finds its runs again)")
    add_flag(p, "--threads", help="torch CPU threads per run (default: each model's)")
    p.add_argument("extra", nargs="*", help="further launcher flags after --, passed to every run")
    p.set_defaults(launcher_flags=add_launcher_flags(p, OWNED_FLAGS))
    return p


def plan_runs(args: argparse.Namespace, runs_dir: Path) -> list[PlannedRun]:
    """Every (model, bonus, seed) run, each resolved and checked: a setting that cannot run
    exits 2 here with the launcher's one-line error, before any run starts."""
    launcher = launcher_for(args.env)
    plain = args.epistemic_bonus == ["0"]
    planned = []
    flags = [*given_flags(args, args.launcher_flags), *args.extra]
    for model, bonus, seed in itertools.product(args.models, args.epistemic_bonus, args.seeds):
        argv = run_argv(args.env, model, bonus, seed, args.trials, args.preset, flags,
                        args.eval_every, args.threads)
        settings = resolve(launcher, [*argv, "--out", str(runs_dir), "--no-progress"])
        label = model if plain else f"{model} β={bonus}"
        planned.append(PlannedRun(label, tuple(argv), args.trials, settings, args.env))
    return planned


def default_out(env: str, planned: Sequence[PlannedRun]) -> Path:
    """``results/compare-<env>-<hash>``: the hash of every planned run's label and resolved
    settings but where it runs (:data:`runs.rundir.IGNORED_SETTINGS`), so a comparison of other
    settings gets a directory of its own and the same comparison finds its runs again."""
    settings = [[run.label, {k: v for k, v in run.config.items() if k not in IGNORED_SETTINGS}]
                for run in planned]
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:8]
    return Path("results") / f"compare-{env}-{digest}"


def trial_line(run: PlannedRun) -> Callable[[TrialResult], None]:
    """A line on stderr per finished trial of ``run``: the runs themselves show no progress bar."""
    def show(r: TrialResult) -> None:
        print(f"{run.label} seed {run.settings.seed}: trial {r.trial}/{run.trials} return "
              f"{r.ret:.1f}", file=sys.stderr, flush=True)

    return show


def run_or_reuse(run: PlannedRun, runs_dir: Path) -> Path:
    """The directory of a finished run made with the same flags and settings; else the run,
    resumed from the checkpoint of an interrupted one, or started."""
    done = find_finished_run(runs_dir, list(run.argv), run.trials, run.config)
    if done is not None:
        print(f"reusing {done}", file=sys.stderr)
        return done
    settings = run.settings
    partial = find_resumable_run(runs_dir, run.argv, run.config)
    if partial is not None:
        print(f"resuming {run.label} seed {run.settings.seed} in {partial}", file=sys.stderr)
        settings = resolve(launcher_for(run.env), ["--resume", str(partial), "--no-progress"])
    else:
        for stale in remove_stale_starts(runs_dir, run.argv):
            print(f"removed {stale}: started and stopped before its first checkpoint",
                  file=sys.stderr)
        print(f"running {run.label} seed {run.settings.seed}", file=sys.stderr)
    tag = lambda d: (d / TAG).write_text(json.dumps(list(run.argv)))  # noqa: E731
    return runner.run(settings, on_start=tag, on_trial=trial_line(run))


def main(argv: Sequence[str] | None = None) -> None:
    given = list(sys.argv[1:] if argv is None else argv)
    p = build_parser()
    args = p.parse_args(given)
    out = args.out
    planned = plan_runs(args, Path("results") if out is None else out / "runs")
    if out is None:  # named from the settings just resolved; resolved again to run under it
        out = default_out(args.env, planned)
        planned = plan_runs(args, out / "runs")
    runs_dir = out / "runs"
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
        (out / COMPARE_RECORD).write_text(json.dumps({"argv": given}) + "\n")
    except OSError as err:
        fail(p.prog, f"--out {out}: cannot write there ({err.strerror or err})")
    print(f"comparison in {out}", file=sys.stderr)
    runs: dict[str, list[Path]] = {}
    for run in planned:
        runs.setdefault(run.label, []).append(run_or_reuse(run, runs_dir))
    target = args.target if args.target is not None else TARGETS.get(args.env, float("inf"))
    write_tables(out, [summary_values(m, dirs, target) for m, dirs in runs.items()])
    plot_curves(out, runs, f"{args.env} ({args.preset} preset)")
    print((out / "summary.md").read_text())
    print(f"results: {out}")

