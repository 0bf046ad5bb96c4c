"""``python -m runs.record RUN_DIR [RUN_DIR ...]``: keep a run's results in the repository.

Copies ``config.json``, ``trials.csv`` and ``learning_curve.png`` (never the checkpoint) into
``docs/results/<task>/<run-dir-name>/`` and writes ``run.json`` beside them: the commit, the
date, the machine, the torch threads, the wall time, the trials run and whether the run was cut
off. Recording a run again replaces its record, so a running run's record can be refreshed;
a record of a run of other settings (any setting of ``config.json`` but the device: trials,
episode length, training, planner, model) is kept unless ``--replace`` says otherwise, and
``--name`` records the new run beside it.
"""
from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from runs.argtypes import CleanParser
from runs.curate.records import DEFAULT_DEST, Machine, RecordError, RunMeta
from runs.launch.run_names import config_run_name
from runs.rundir.atomic import write_file
from runs.rundir.config import upgrade_config
from runs.rundir.differences import config_changes, distinct_name
from runs.rundir.errors import RunFileError, RunWriteError
from runs.rundir.json_files import json_bytes, read_argv, read_json
from runs.rundir.names import ARGV, CODE_JSON, CONFIG, LEARNING_CURVE, RUN_JSON, TRIALS
from runs.rundir.provenance import REPO, cpu_model, git_commit, resume_changes
from runs.rundir.trials import plot_learning_curve, read_trial_table

COPIED = (CONFIG, TRIALS, LEARNING_CURVE)
"""The files a record copies from its run directory."""
NEEDED_COLUMNS = ("trial", "return", "wall_s")
RESULTS_FOLDER = "results"
"""The folder the launchers write runs under by default (``--out``): a record's ``source``
outside the repository keeps the path from the last one on (:func:`source_of`)."""


def run_code(run_dir: Path, repo: Path, exclude: Path | None = None,
             ) -> tuple[str | None, bool | None, tuple[str, ...], bool]:
    """``(commit, dirty, other commits of resumes, resumed)`` of the code that ran ``run_dir``:
    from its ``code.json``, else (a run from before it existed) ``repo``'s HEAD and state
    outside ``exclude``, and ``resumed`` False (unknown)."""
    path = run_dir / CODE_JSON
    if not path.is_file():
        sha, dirty = git_commit(repo, exclude=exclude)
        return sha, dirty, (), False
    code = _read_json(path)
    try:
        resumes = code.get("resumed") or []
        dirty = code.get("dirty") or any(r.get("dirty") for r in resumes)
        others = tuple(dict.fromkeys(r["commit"] for r in resumes
                                     if r.get("commit") and r["commit"] != code.get("commit")))
        return code.get("commit"), dirty, others, bool(resumes)
    except (AttributeError, KeyError, TypeError) as err:
        raise RecordError(f"{path}: not a readable code record ({type(err).__name__})") from None


def _resume_changes(run_dir: Path, key: str) -> tuple[str, ...]:
    """:func:`runs.rundir.resume_changes` of ``run_dir``'s ``code.json`` (none without one)."""
    path = run_dir / CODE_JSON
    return tuple(resume_changes(_read_json(path), key)) if path.is_file() else ()


def _read_json(path: Path, kind: type = dict) -> Any:
    """:func:`runs.rundir.read_json`, its error a ``RecordError`` (the same one line)."""
    try:
        return read_json(path, kind)
    except RunFileError as err:
        raise RecordError(str(err)) from None


def read_run_dir(run_dir: Path) -> tuple[dict[str, Any], list[dict[str, str]]]:
    """``config.json`` and the rows of ``trials.csv`` of a run; ``RecordError`` if unusable."""
    if not run_dir.is_dir():
        raise RecordError(f"{run_dir}: not a directory")
    config_path, trials_path = run_dir / CONFIG, run_dir / TRIALS
    for path in (config_path, trials_path):
        if not path.is_file():
            raise RecordError(f"{run_dir}: not a run directory (no {path.name})")
    config = upgrade_config(_read_json(config_path))
    if not isinstance(config.get("task"), str):
        raise RecordError(f"{config_path}: no \"task\"")
    try:
        columns, rows = read_trial_table(trials_path)
    except RunFileError as err:
        raise RecordError(str(err)) from None
    missing = [c for c in NEEDED_COLUMNS if c not in columns]
    if missing:
        raise RecordError(f"{trials_path}: no column {', '.join(missing)}")
    if not rows:
        raise RecordError(f"{trials_path}: no finished trial yet")
    for i, row in enumerate(rows, start=2):  # line numbers as an editor shows them
        try:
            int(row["trial"]), float(row["return"]), float(row["wall_s"])
        except (TypeError, ValueError):
            raise RecordError(f"{trials_path}: line {i}: trial, return or wall_s is not a "
                              "number") from None
    return config, rows


def usable_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def gpu_name() -> str | None:
    """The first CUDA device's name, or None (no torch, no CUDA)."""
    try:
        import torch
    except ImportError:
        return None
    return torch.cuda.get_device_name(0) if torch.cuda.is_available() else None


def this_machine() -> Machine:
    return Machine(cpu=cpu_model(), cores=usable_cores(), gpu=gpu_name())


def torch_threads(run_dir: Path, config: dict[str, Any]) -> tuple[int | None, str]:
    """The ``--threads`` the run was launched with and a note; None when it was not given.

    config.json does not hold it, argv.json (the launch flags, kept for ``--resume``) does."""
    if isinstance(config.get("threads"), int):
        return config["threads"], CONFIG
    from runs.launch.models import MODELS

    model = config.get("model")
    threads = MODELS[model].default_threads if model in MODELS else None
    default = (f"default: {threads} for the {model}" if threads is not None
               else "default: torch's, all usable cores")
    argv_path = run_dir / ARGV
    try:
        argv = read_argv(argv_path)
    except RunFileError:
        return None, "not known (no argv.json)"
    for i, arg in enumerate(argv):
        value = None
        if arg == "--threads" and i + 1 < len(argv):
            value = argv[i + 1]
        elif isinstance(arg, str) and arg.startswith("--threads="):
            value = arg.split("=", 1)[1]
        if value is not None:
            try:
                return int(value), "--threads"
            except ValueError:
                break
    return None, default


def _utc(timestamp: float | None = None) -> str:
    if timestamp is None:
        return datetime.now(timezone.utc).isoformat(timespec="seconds")
    return datetime.fromtimestamp(timestamp, timezone.utc).isoformat(timespec="seconds")


def source_of(run_dir: Path, repo: Path) -> str:
    """Where a record's run lived, as ``run.json``'s ``source`` says it: relative to ``repo``
    when inside it, else from the last folder named ``results`` on (``/scratch/x/results/cmp/
    run-s0`` gives ``results/cmp/run-s0``), else the run directory's name. A record should not
    name the folders of the machine that made it."""
    path = run_dir.resolve()
    try:
        return path.relative_to(repo.resolve()).as_posix()
    except ValueError:
        pass
    parts = path.parts
    last = max((i for i, part in enumerate(parts) if part == RESULTS_FOLDER), default=None)
    return "/".join(parts[last:]) if last is not None else path.name


def record_name(config: dict[str, Any]) -> str:
    """A record's name from its settings: :func:`runs.launch.run_names.config_run_name` with a tag
    before the seed for every setting in which the run differs from today's preset of its
    task, model, optimiser, propagation and bonus, but for the trial count and the planning
    dtype (:data:`runs.curate.today.ASIDE`): ``reacher3d-ensemble-tsinf-fast-pop200-s0``."""
    from runs.curate.today import named_flags, todays_config, without_aside

    name = config_run_name(config)
    today = todays_config(config["task"], config["model"], int(config["seed"]),
                          named_flags(config))
    return name if today is None else distinct_name(name, without_aside(config), today)


def record_path(dest: Path, run_dir: Path, config: dict[str, Any], name: str | None = None) -> Path:
    """Where the record of ``run_dir`` goes: ``dest/<task>/<name>``, the name made from its
    settings (:func:`record_name`) unless given, not the run directory's, which carries a
    ``-2`` when another run took the name first."""
    if name is not None and (not name or "/" in name or name.startswith(".")):
        raise RecordError(f"record name '{name}' must be a plain folder name")
    return dest / config["task"] / (name or record_name(upgrade_config(config)))


def record_run(run_dir: Path, dest: Path = DEFAULT_DEST, *, resumed: bool = False,
               restarted: bool = False, repo: Path = REPO, name: str | None = None,
               replace: bool = False) -> Path:
    """Copy ``run_dir``'s results into its record under ``dest`` (named ``name``, else from its
    settings) and write ``run.json``.

    A record already there is replaced, unless its run had other settings
    (:func:`config_changes`: any of ``config.json`` but the device) and ``replace`` is false
    (``RecordError``): a rerun at a new preset, or a short try of the same one, must not erase
    the evidence of the old one. ``resumed``/``restarted`` stay true once
    recorded, since refreshing a resumed run's record does not undo its pause."""
    config, rows = read_run_dir(run_dir)
    target = record_path(dest, run_dir, config, name)
    if not replace:
        _refuse_other_settings(target, config)
    previous = _previous_meta(target, run_dir, repo)
    # before writing, so the record itself does not count as a change
    sha, dirty, others, was_resumed = run_code(run_dir, repo, exclude=dest)
    threads, threads_note = torch_threads(run_dir, config)
    redraw = _plot_is_stale(run_dir)
    meta = RunMeta(
        run=target.name, task=config["task"], source=source_of(run_dir, repo),
        commit=sha, dirty=dirty, date=_utc(),
        last_trial_at=_utc((run_dir / TRIALS).stat().st_mtime),
        machine=this_machine(), torch_threads=threads, torch_threads_note=threads_note,
        wall_s=float(rows[-1]["wall_s"]), trials=int(rows[-1]["trial"]),
        resumed=resumed or was_resumed or bool(previous.get("resumed")),
        restarted=restarted or bool(previous.get("restarted")),
        learning_curve="redrawn" if redraw else "copied", resumed_with=others,
        planning_dtype_changes=_resume_changes(run_dir, "planning_dtype"),
        cpu_changes=_resume_changes(run_dir, "cpu"),
    )
    _write_record(run_dir, target, meta, redraw)
    return target


def _refuse_other_settings(target: Path, config: dict[str, Any]) -> None:
    """``RecordError`` naming the differences (and a name to keep both under) when the record
    at ``target`` is of a run of other settings than ``config``."""
    if not (target / CONFIG).is_file():
        return
    try:
        recorded = upgrade_config(read_json(target / CONFIG))
    except RunFileError:  # a damaged record is replaced, as one of the same settings
        return
    changes = config_changes(recorded, config) if recorded else ""
    if changes:
        raise RecordError(
            f"{target} records a run of other settings ({changes}); keep both with "
            f"--name {distinct_name(target.name, config, recorded)}, or pass --replace")


def _previous_meta(target: Path, run_dir: Path, repo: Path) -> dict[str, Any]:
    """The ``run.json`` of the record at ``target`` (empty when none or unreadable), noting on
    stderr when it recorded another run."""
    if not (target / RUN_JSON).is_file():
        return {}
    try:
        previous = read_json(target / RUN_JSON)
    except RunFileError:
        return {}
    if previous.get("source") not in (None, source_of(run_dir, repo), str(run_dir.resolve())):
        print(f"note: {target} held a record of {previous['source']}; replacing it",
              file=sys.stderr)
    return previous


def _plot_is_stale(run_dir: Path) -> bool:
    """Whether the run's learning curve is missing or older than its ``trials.csv``: the
    launcher draws it only when a run ends, so a running run's is."""
    plot = run_dir / LEARNING_CURVE
    return not plot.is_file() or plot.stat().st_mtime < (run_dir / TRIALS).stat().st_mtime


def _write_record(run_dir: Path, target: Path, meta: RunMeta, redraw: bool) -> None:
    """The files of :data:`COPIED`, the plot redrawn where ``redraw``, and ``run.json``, put in
    ``target``. The new record is built beside the old one and swapped in, so a failed copy
    leaves the old intact."""
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = target.parent / f".{target.name}.tmp"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    for name in COPIED:
        if (run_dir / name).is_file():
            shutil.copy2(run_dir / name, staging / name)
    if redraw:
        plot_learning_curve(staging, target.name)
    try:
        write_file(staging / RUN_JSON, json_bytes(meta.to_json(), indent=2))
    except RunWriteError as err:
        raise RecordError(str(err)) from None
    if target.exists():
        shutil.rmtree(target)
    staging.rename(target)


def main(argv: Sequence[str] | None = None) -> None:
    p = CleanParser(prog="python -m runs.record", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dirs", nargs="+", type=Path, metavar="RUN_DIR")
    p.add_argument("--dest", type=Path, default=DEFAULT_DEST,
                   help="where records go, one folder per task (default: %(default)s)")
    p.add_argument("--resumed", action="store_true",
                   help="the run was cut off and continued with --resume (its code.json says so "
                   "where it has one; its wall_s excludes the pause)")
    p.add_argument("--restarted", action="store_true",
                   help="the run was cut off and started again from trial 0")
    p.add_argument("--name", help="the record's folder name (default: from the run's settings); "
                   "one RUN_DIR only")
    p.add_argument("--replace", action="store_true",
                   help="replace a record of the same name even if its run had other settings")
    args = p.parse_args(argv)
    if args.name is not None and len(args.run_dirs) > 1:
        p.error(f"--name '{args.name}' names one record; got {len(args.run_dirs)} run directories")
    try:  # check every run before writing any record
        for run_dir in args.run_dirs:
            read_run_dir(run_dir)
        for run_dir in args.run_dirs:
            target = record_run(run_dir, args.dest, resumed=args.resumed, restarted=args.restarted,
                                name=args.name, replace=args.replace)
            print(f"recorded {run_dir} -> {target}")
    except (RecordError, OSError) as err:
        p.error(str(err))


if __name__ == "__main__":
    main()
