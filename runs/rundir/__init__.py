"""A run directory: its file names, and reading and writing them, as data that may come from
anyone.

A run directory holds ``argv.json`` (the command line), ``config.json`` (every resolved
setting), ``code.json`` (the commit of its start and of each resume), ``trials.csv`` (a row per
finished trial, written as it ends), ``checkpoint.pt`` (after every trial, what ``--resume``
continues from) and ``learning_curve.png``. Every other module of ``runs`` names these files,
and reads and writes them, through this package.

Run directories are passed around (to replay a model, to score it on other data, to continue
it), so nothing read from one may run code here: the JSON files are parsed as JSON and checked
for the shape their readers need, and ``checkpoint.pt`` holds only tensors, numbers, strings,
lists and dicts, which torch's weights-only unpickler loads without calling anything else.
Every problem is a :class:`RunFileError` whose message is one line naming the file; the
command lines print it and exit 2. torch is imported only by the checkpoint functions and
matplotlib only by the plot, so the record tools read run directories without either.

Every file of a run directory is written by :func:`write_files`, so that a kill at any instant
leaves each file either as it was or as it was meant to be, never in between: the new contents
go to a temporary file beside it, are flushed and fsynced, and replace the old by a rename
(atomic on POSIX), whose directory is fsynced in turn. ``trials.csv`` is rewritten whole as each
trial ends, so it never holds half a row, and the checkpoint's trial count says which of its
rows a resume keeps (:func:`resumable_trials`). Two environment variables reach the instants
between those steps on purpose, for the tests: :data:`WRITE_FAULT` and :data:`WRITE_TRACE`.

The modules, one concern each; every name is re-exported here:

- :mod:`runs.rundir.names`: the file names of a run directory and of a record, and where
  records are kept;
- :mod:`runs.rundir.errors`: :class:`RunFileError` and :class:`RunWriteError`;
- :mod:`runs.rundir.atomic`: the one writer (:func:`write_files`, :func:`write_file`), its test
  hooks, and a fresh run directory (:func:`new_run_dir`);
- :mod:`runs.rundir.json_files`: reading the JSON files as data, and their bytes;
- :mod:`runs.rundir.config`: ``config.json``, read under today's names (:func:`upgrade_config`);
- :mod:`runs.rundir.trials`: ``trials.csv`` (:class:`TrialLog`, :func:`resumable_trials`) and
  ``learning_curve.png``;
- :mod:`runs.rundir.checkpoint`: ``checkpoint.pt``, saved and loaded without running code;
- :mod:`runs.rundir.provenance`: ``code.json``, the commit and the CPU;
- :mod:`runs.rundir.starts`: the files a fresh run starts with and those a resume rewrites
  (:func:`start_run`, :func:`continue_run`);
- :mod:`runs.rundir.published`: the published PETS figures (``runs/data/published_pets.json``);
- :mod:`runs.rundir.png`: a figure of the commands saved as PNG by the one writer
  (:func:`save_figure`).
"""
from __future__ import annotations

from runs.rundir.atomic import (
    WRITE_FAULT,
    WRITE_TRACE,
    new_run_dir,
    remove_temporaries,
    write_file,
    write_files,
)
from runs.rundir.checkpoint import (
    CONVERT,
    PLAIN,
    buffer_size,
    impurity,
    load_checkpoint,
    save_checkpoint,
)
from runs.rundir.config import (
    ADDED_MODEL_SETTINGS,
    ADDED_PLANNER_SETTINGS,
    IGNORED_SETTINGS,
    RENAMED_MODEL_SETTINGS,
    config_bytes,
    read_config,
    upgrade_config,
    write_config,
)
from runs.rundir.errors import RunFileError, RunWriteError
from runs.rundir.json_files import argv_bytes, json_bytes, jsonable, read_argv, read_json
from runs.rundir.names import (
    ARGV,
    CHECKPOINT,
    CODE_JSON,
    COMPARE_ARGV,
    CONFIG,
    LEARNING_CURVE,
    RECORDS,
    RUN_JSON,
    TRIALS,
)
from runs.rundir.png import save_figure
from runs.rundir.provenance import (
    REPO,
    code_bytes,
    code_record,
    cpu_model,
    git_commit,
    note_code,
    resume_changes,
)
from runs.rundir.published import PUBLISHED, published_figures, read_published
from runs.rundir.starts import continue_run, start_beside, start_run, unfinished_runs
from runs.rundir.trials import (
    TRIAL_COLUMNS,
    TrialLog,
    plot_learning_curve,
    read_trial_table,
    read_trials,
    resumable_trials,
)

__all__ = [
    "ADDED_MODEL_SETTINGS", "ADDED_PLANNER_SETTINGS", "ARGV", "CHECKPOINT", "CODE_JSON",
    "COMPARE_ARGV", "CONFIG", "CONVERT", "IGNORED_SETTINGS", "LEARNING_CURVE", "PLAIN",
    "PUBLISHED", "RECORDS", "RENAMED_MODEL_SETTINGS", "REPO", "RUN_JSON", "TRIALS",
    "TRIAL_COLUMNS", "WRITE_FAULT", "WRITE_TRACE", "RunFileError", "RunWriteError", "TrialLog",
    "argv_bytes", "buffer_size", "code_bytes", "code_record", "config_bytes", "continue_run",
    "cpu_model",
    "git_commit", "impurity", "json_bytes", "jsonable", "load_checkpoint", "new_run_dir",
    "note_code", "plot_learning_curve", "read_argv", "read_config", "read_json",
    "published_figures", "read_published", "read_trial_table", "read_trials", "remove_temporaries",
    "resumable_trials", "resume_changes", "save_checkpoint", "save_figure", "start_beside",
    "start_run",
    "unfinished_runs",
    "upgrade_config",
    "write_config",
    "write_file", "write_files",
]
