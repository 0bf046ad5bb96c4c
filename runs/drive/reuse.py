"""Which run of a planned run's settings is already on disk: a finished one to reuse, an
interrupted one to resume, or a start killed before its first checkpoint to clear away; and
the one body that goes on with a planned run (:func:`run_or_reuse`), in ``runs.compare``'s
process and on each of ``runs.sweep``'s Ray workers alike.

A run on disk is the planned run when its ``config.json`` (read under today's names,
:func:`runs.rundir.read_config`) equals the planned settings but where it ran
(:data:`runs.rundir.IGNORED_SETTINGS`); a finished run of more trials than planned is reused
too. The ``compare_argv.json`` tag is kept as the record of the command line a run was planned
with and of when its start or resume began, not as the key."""
from __future__ import annotations

import shutil
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from pets_torch.loop import TrialResult
from runs.drive.plan import PlannedRun, where_free
from runs.launch import runner
from runs.launch.owners import launcher_for
from runs.launch.settings import resolve
from runs.rundir.atomic import write_file
from runs.rundir.config import read_config
from runs.rundir.errors import RunFileError
from runs.rundir.json_files import argv_bytes
from runs.rundir.names import ARGV, CHECKPOINT, COMPARE_ARGV, CONFIG, TRIALS
from runs.rundir.trials import read_trials

Config = Mapping[str, Any]


def same_run(saved: Config, planned: Config, any_trials: bool = False) -> bool:
    """Whether a run of ``config.json`` ``saved`` is the planned run of ``planned``: equal but
    where it ran, and with ``any_trials`` but its trial count too (which only ends the loop:
    the first N trials of a longer run are those of a run of N)."""
    def key(config: Config) -> dict[str, Any]:
        return {k: v for k, v in where_free(config).items() if not (any_trials and k == "trials")}

    return key(saved) == key(planned)


def run_configs(runs_dir: Path) -> list[tuple[Path, dict[str, Any]]]:
    """Every directory in ``runs_dir`` with its ``config.json``, in name order; one without a
    readable config (not a run, or one from a crafted file) is left out."""
    if not runs_dir.is_dir():
        return []
    found = []
    for run in sorted(runs_dir.iterdir()):
        try:
            found.append((run, read_config(run / CONFIG)))
        except RunFileError:
            continue
    return found


def matching_runs(runs_dir: Path, config: Config, any_trials: bool = False) -> list[Path]:
    """The directories in ``runs_dir`` of the run of ``config`` (:func:`same_run`)."""
    return [run for run, saved in run_configs(runs_dir) if same_run(saved, config, any_trials)]


def trial_rows(run: Path) -> list[dict[str, str]]:
    """The rows of ``run``'s ``trials.csv``; none while it is missing or being written."""
    try:
        return read_trials(run / TRIALS)
    except (OSError, ValueError):
        return []


def find_finished_run(runs_dir: Path, config: Config, trials: int) -> Path | None:
    """A run of ``config`` in ``runs_dir`` (any trial count) that has finished ``trials`` MPC
    trials or more."""
    return next((run for run in matching_runs(runs_dir, config, any_trials=True)
                 if len(trial_rows(run)) >= trials + 1), None)


def find_resumable_run(runs_dir: Path, config: Config) -> Path | None:
    """An unfinished run of ``config`` (its trial count too: a resume goes on to the count it
    was started with) that has a checkpoint to continue from; the one furthest along if there
    are several."""
    resumable = [run for run in matching_runs(runs_dir, config)
                 if (run / CHECKPOINT).is_file() and (run / ARGV).is_file()]
    # max keeps the first of equals: the first in name order, as the runs are listed
    return max(resumable, key=lambda run: len(trial_rows(run)), default=None)


def remove_stale_starts(runs_dir: Path, config: Config) -> list[Path]:
    """Delete the directories of starts of ``config`` killed before their first checkpoint
    (they hold nothing a restart could continue, and would leave the fresh start a suffixed
    name); returns what was deleted. Only directories tagged by compare or sweep
    (``compare_argv.json``) without ``checkpoint.pt`` qualify: a launcher's own start is left."""
    stale = [run for run in matching_runs(runs_dir, config)
             if (run / COMPARE_ARGV).is_file() and not (run / CHECKPOINT).exists()]
    for run in stale:
        shutil.rmtree(run, ignore_errors=True)
    return stale


def launch_argv(runs_dir: Path, run: PlannedRun, what: str) -> list[str]:
    """The launcher command line that goes on with ``run`` in ``runs_dir``: ``--resume`` of its
    interrupted run furthest along, else its own with ``--out runs_dir``, after clearing the
    starts killed before their first checkpoint. Says which on stderr, naming the run ``what``."""
    partial = find_resumable_run(runs_dir, run.config)
    if partial is not None:
        print(f"resuming {what} in {partial}", file=sys.stderr)
        return ["--resume", str(partial), "--no-progress"]
    for stale in remove_stale_starts(runs_dir, run.config):
        print(f"removed {stale}: started and stopped before its first checkpoint", file=sys.stderr)
    print(f"running {what}", file=sys.stderr)
    return [*run.argv, "--out", str(runs_dir), "--no-progress"]


def tagger(argv: Sequence[str]) -> Callable[[Path], None]:
    """The ``on_start`` hook that tags a started or resumed run directory with the planned
    ``argv`` (``compare_argv.json``): what was asked, and by its time when this start began."""
    tag = argv_bytes(list(argv))
    return lambda run_dir: write_file(run_dir / COMPARE_ARGV, tag)


def run_or_reuse(run: PlannedRun, runs_dir: Path, what: str,
                 on_trial: Callable[[TrialResult], None] | None = None) -> Path:
    """The directory of ``run`` in ``runs_dir``: a finished run of its settings, reused; else
    the run, resumed from the checkpoint of an interrupted one, or started. ``what`` names it in
    the line on stderr that says which; ``on_trial`` sees each trial run here."""
    done = find_finished_run(runs_dir, run.config, run.trials)
    if done is not None:
        print(f"reusing {done}", file=sys.stderr)
        return done
    settings = resolve(launcher_for(run.env), launch_argv(runs_dir, run, what))
    return runner.run(settings, on_start=tagger(run.argv), on_trial=on_trial)
