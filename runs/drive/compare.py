"""``python -m runs.compare``: run models over seeds and tabulate and plot their learning.

Writes ``summary.csv`` (mean, std, min, max and n over seeds per column), ``summary.md`` (mean
and min-max) and ``learning_curves.png`` (mean and min-max band over seeds per model) under
``--out``, by default ``results/compare-<env>-<hash of the resolved settings>``. Each (model,
bonus, seed) run lives in ``--out/runs``: a finished run with the same settings is reused, an
interrupted one resumed from its checkpoint. The launchers' flags (``--population``,
``--horizon``, ...) go to every run, but those it sets for each run itself
(:data:`runs.drive.plan.OWNED_FLAGS`), which it refuses after ``--``.
"""
from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pets_torch.loop import TrialResult
from pets_torch.tasks import TASKS, make_task
from runs.argtypes import CleanParser, csv_of, finite_float, nonnegative_int
from runs.drive.plan import (
    OWNED_FLAGS,
    add_launcher_flags,
    given_flags,
    model_label,
    preset_trials,
    refuse_owned_flags,
    repeated_value,
    run_argv,
)
from runs.drive.reuse import find_finished_run, launch_argv, tagger
from runs.drive.summary import plot_curves, summary_values, write_tables
from runs.launch import runner
from runs.launch.flags import add_flag, model_name
from runs.launch.models import MODELS
from runs.launch.owners import ENV_NAMES, launcher_for
from runs.launch.settings import RunSettings, fail, resolve
from runs.rundir.config import IGNORED_SETTINGS

TARGETS: dict[str, float] = {name: entry.target_return for name, entry in TASKS.items()
                             if entry.target_return is not None}
"""Return that counts as reached, per task, for the ``trials_to_*`` and ``wall_s_to_*`` columns
(:attr:`pets_torch.tasks.TaskEntry.target_return`)."""
COMPARE_RECORD = "compare.json"
"""``--out/compare.json``: the comparison's own command line, rewritten at every start."""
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


def build_parser() -> CleanParser:
    """The comparison's flags; those it passes to the runs are typed as the launchers type them."""
    p = CleanParser(prog="python -m runs.compare", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="cartpole", choices=ENV_NAMES,
                   help="task name, or custom (then --env-id ID --reward M:F after --; "
                   "default: %(default)s)")
    p.add_argument("--models", type=csv_of(model_name), default=["ensemble"],
                   help=f"comma-separated, from: {', '.join(MODELS)} (default: ensemble)")
    p.add_argument("--seeds", type=csv_of(nonnegative_int), default=["0", "1", "2"],
                   help="comma-separated (default: 0,1,2)")
    p.add_argument("--epistemic-bonus", type=csv_of(finite_float), default=["0"],
                   help="comma-separated BETA values; each model runs with each (default: 0)")
    add_flag(p, "--eval-every")
    add_flag(p, "--preset")
    add_flag(p, "--trials", help="MPC trials per run (default: the task's preset's)")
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
    planned = []
    flags = [*given_flags(args, args.launcher_flags), *args.extra]
    for model, bonus, seed in itertools.product(args.models, args.epistemic_bonus, args.seeds):
        trials = args.trials or preset_trials(launcher, args.env, model, args.preset, flags)
        argv = run_argv(args.env, model, bonus, seed, trials, args.preset, flags,
                        args.eval_every, args.threads)
        settings = resolve(launcher, [*argv, "--out", str(runs_dir), "--no-progress"])
        label = model_label(model, bonus, args.epistemic_bonus)
        planned.append(PlannedRun(label, tuple(argv), trials, settings, args.env))
    return planned


def task_target(env: str, planned: Sequence[PlannedRun]) -> float:
    """The task's target return (:data:`TARGETS`), or infinity (no run reaches it) with a
    note where the runs' episodes are not the task's length: a return over other episodes is
    not comparable with it."""
    target = TARGETS.get(env, float("inf"))  # none for a custom env: give --target R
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
    """The directory of a finished run of the same settings; else the run, resumed from the
    checkpoint of an interrupted one, or started."""
    done = find_finished_run(runs_dir, run.config, run.trials)
    if done is not None:
        print(f"reusing {done}", file=sys.stderr)
        return done
    argv = launch_argv(runs_dir, run.argv, run.config, f"{run.label} seed {run.settings.seed}")
    settings = (run.settings if argv[0] != "--resume"
                else resolve(launcher_for(run.env), argv))
    return runner.run(settings, on_start=tagger(run.argv), on_trial=trial_line(run))


def main(argv: Sequence[str] | None = None) -> None:
    given = list(sys.argv[1:] if argv is None else argv)
    p = build_parser()
    args = p.parse_args(given)
    for flag, values in (("--models", args.models), ("--seeds", args.seeds),
                         ("--epistemic-bonus", args.epistemic_bonus)):
        dup = repeated_value(values)
        if dup is not None:
            p.error(f"{flag} lists '{dup}' twice")
    refuse_owned_flags(p, args.extra, "the comparison")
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
    trials = {run.label: run.trials for run in planned}  # a reused run may have more
    target = args.target if args.target is not None else task_target(args.env, planned)
    write_tables(out, [summary_values(m, dirs, target, trials[m]) for m, dirs in runs.items()])
    plot_curves(out, runs, f"{args.env} ({args.preset} preset)", trials)
    print((out / "summary.md").read_text())
    print(f"results: {out}")

