"""Which run of a planned command line is already on disk: a finished one to reuse, an
interrupted one to resume, or a start killed before its first checkpoint to clear away; the
one logic of ``runs.compare`` and ``runs.sweep`` (on each Ray worker) alike."""
from __future__ import annotations

import shutil
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from runs.rundir.atomic import write_file
from runs.rundir.config import upgrade_config
from runs.rundir.errors import RunFileError
from runs.rundir.json_files import argv_bytes, read_argv, read_json
from runs.rundir.names import ARGV, CHECKPOINT, COMPARE_ARGV, CONFIG, TRIALS
from runs.rundir.trials import read_trials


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
        meta, trials_csv, config = run / COMPARE_ARGV, run / TRIALS, run / CONFIG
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
            argv = canonical_argv(read_argv(run / COMPARE_ARGV))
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


def launch_argv(runs_dir: Path, argv: Sequence[str], settings: dict, what: str
                ) -> list[str]:
    """The launcher command line that goes on with the planned run ``argv`` (``settings``: its
    resolved ``config.json``) in ``runs_dir``: ``--resume`` of its interrupted run furthest
    along, else ``argv`` itself with ``--out runs_dir``, after clearing the starts killed
    before their first checkpoint. Says which on stderr, naming the run ``what``."""
    partial = find_resumable_run(runs_dir, argv, settings)
    if partial is not None:
        print(f"resuming {what} in {partial}", file=sys.stderr)
        return ["--resume", str(partial), "--no-progress"]
    for stale in remove_stale_starts(runs_dir, argv):
        print(f"removed {stale}: started and stopped before its first checkpoint", file=sys.stderr)
    print(f"running {what}", file=sys.stderr)
    return [*argv, "--out", str(runs_dir), "--no-progress"]


def tagger(argv: Sequence[str]) -> Callable[[Path], None]:
    """The ``on_start`` hook that tags a fresh run directory with the planned ``argv``
    (``compare_argv.json``), by which :func:`find_finished_run` finds it again."""
    tag = argv_bytes(list(argv))
    return lambda run_dir: write_file(run_dir / COMPARE_ARGV, tag)
