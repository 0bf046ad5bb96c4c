"""A run directory's starts: the files a fresh run begins with and those each resume rewrites,
each set written together by :func:`runs.rundir.atomic.write_files`, so that the runner makes
one call for either and a start that fails leaves the directory as it was."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from runs.rundir.atomic import new_run_dir, remove_temporaries, write_files
from runs.rundir.config import config_bytes, read_config
from runs.rundir.errors import RunFileError, RunWriteError
from runs.rundir.json_files import argv_bytes, read_argv
from runs.rundir.names import ARGV, CODE_JSON, CONFIG, TRIALS
from runs.rundir.provenance import code_bytes, code_record
from runs.rundir.trials import TrialLog, read_trials, resumable_trials


def start_run(root: Path, name: str, config: dict[str, Any], argv: Sequence[str],
              planning_dtype: str | None) -> tuple[Path, TrialLog]:
    """A fresh run directory ``root/name`` (``name-2``... if taken) holding ``config.json``,
    ``code.json``, an empty ``trials.csv`` and ``argv.json``, written together; and its trial
    log. OSError where the directory cannot be made; RunWriteError where its files cannot be
    written, after removing the directory (it stays only where a rename failed midway, to be
    seen)."""
    run_dir = new_run_dir(root, name)
    code = code_bytes(code_record(run_dir, None, planning_dtype=planning_dtype))
    config_file, argv_file = config_bytes(config), argv_bytes(argv)
    log = TrialLog(run_dir)
    try:
        # argv.json last: a directory that has it has the others, and resumes
        write_files({run_dir / CONFIG: config_file, run_dir / CODE_JSON: code,
                     log.path: log.contents(), run_dir / ARGV: argv_file})
    except RunWriteError:
        try:
            run_dir.rmdir()
        except OSError:
            pass
        raise
    return run_dir, log


def continue_run(run_dir: Path, after: int | None, buffered: int | None,
                 config: dict[str, Any], argv: Sequence[str],
                 planning_dtype: str | None) -> tuple[TrialLog, list[str]]:
    """Set ``run_dir`` up to go on after trial ``after`` (None: it has no checkpoint yet and
    starts over), whose checkpoint holds ``buffered`` transitions; its trial log and the notes
    to print.

    ``trials.csv`` keeps the rows of every trial the checkpoint has and drops those after it
    (written after the checkpoint, or cut short by a kill), with a note; rows that disagree
    with it otherwise are a RunFileError. Then the resume's files are written together:
    ``config.json`` and ``argv.json`` where the command line (``config``, ``argv``: today's)
    changed them (``--trials N``, ``--dtype D``; config first, so a resume cut between the two
    renames is refused and the same flags mend it), ``code.json`` with this resume added (left
    as it is, with a note, where it is damaged), ``trials.csv`` as kept. RunWriteError where
    they cannot be written (its ``changed`` says whether any file was)."""
    kept, dropped = resumable_trials(run_dir, after, buffered)
    log = TrialLog(run_dir, kept)
    files: dict[Path, bytes] = {}
    if read_argv(run_dir / ARGV) != list(argv):
        files[run_dir / CONFIG] = config_bytes(config)
        files[run_dir / ARGV] = argv_bytes(argv)
    planned_before = read_config(run_dir / CONFIG).get("model_config", {}).get("planning_dtype")
    notes = []
    try:
        code = code_record(run_dir, after, planning_dtype=planning_dtype,
                           planned_before=planned_before)
        files[run_dir / CODE_JSON] = code_bytes(code)
    except RunFileError as err:  # a damaged code.json: left as it is, the run goes on
        notes.append(f"note: did not add this resume to {CODE_JSON}: {err}")
    files[log.path] = log.contents()
    write_files(files)
    remove_temporaries(run_dir)
    if dropped is not None and after is not None:  # starting over drops every row anyway
        notes.append(f"note: {dropped}")
    return log, notes


def unfinished_runs(root: Path, name: str, config: dict[str, Any]) -> list[tuple[Path, int]]:
    """The run directories a fresh start of ``name`` would sit beside (``root/name``,
    ``root/name-2``... as :func:`runs.rundir.atomic.new_run_dir` names them) whose
    ``config.json`` is ``config`` and whose ``trials.csv`` ends before its last trial:
    ``(directory, finished MPC trials)``, the furthest along first. A directory that cannot be
    read as a run is left out."""
    if not root.is_dir():
        return []
    found = []
    for path in root.iterdir():
        suffix = path.name[len(name) + 1:]
        if not (path.name == name or (path.name.startswith(f"{name}-") and suffix.isdigit())):
            continue
        try:
            if not (path / ARGV).is_file() or read_config(path / CONFIG) != config:
                continue
            rows = read_trials(path / TRIALS) if (path / TRIALS).is_file() else []
        except (RunFileError, OSError):
            continue
        if len(rows) < int(config.get("trials", 0)) + 1:  # trial 0 is the random one
            found.append((path, max(len(rows) - 1, 0)))
    return sorted(found, key=lambda item: (-item[1], item[0].name))


def start_beside(root: Path, name: str, config: dict[str, Any], argv: Sequence[str],
                 planning_dtype: str | None
                 ) -> tuple[Path, TrialLog, list[tuple[Path, int]]]:
    """:func:`start_run`, and the unfinished runs of the same settings the fresh one starts
    beside (:func:`unfinished_runs`, looked for before it is made)."""
    beside = unfinished_runs(root, name, config)
    return (*start_run(root, name, config, argv, planning_dtype), beside)
