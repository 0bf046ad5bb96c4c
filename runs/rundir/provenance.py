"""A run's ``code.json``: the commit, work-tree state, CPU, host and process id of its start
and of each resume, and how to read them off the checkout and the machine."""
from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path
from typing import Any

from runs.rundir.atomic import write_file
from runs.rundir.errors import RunFileError
from runs.rundir.json_files import json_bytes, read_json
from runs.rundir.names import CODE_JSON, RECORDS

REPO = Path(__file__).resolve().parents[2]
"""The checkout whose commit a run notes."""


def code_record(run_dir: Path, after_trial: int | None, repo: Path = REPO, *,
                planning_dtype: str | None = None,
                planned_before: str | None = None) -> dict[str, Any]:
    """What ``run_dir/code.json`` holds for a fresh run (``after_trial`` None), or once the
    code of a resume after ``after_trial`` is added to it; nothing is written. Outside a git
    checkout the commit is null. ``planning_dtype``: that of the trials from here on
    (``--resume --dtype`` can change it); ``planned_before``: that of the trials so far, kept
    as the start's where code.json does not say it yet (a run started before it did).
    RunFileError (one line) for a code.json that is not one."""
    sha, dirty = git_commit(repo, exclude=repo / RECORDS)
    path = run_dir / CODE_JSON
    # host and process: on a cluster, which node's logs to read; a test finds the run's node
    entry: dict[str, Any] = {"after_trial": after_trial, "commit": sha, "dirty": dirty,
                             "cpu": cpu_model(), "host": platform.node() or None,
                             "pid": os.getpid()}
    if planning_dtype is not None:
        entry["planning_dtype"] = planning_dtype
    if after_trial is None or not path.is_file():
        code: dict[str, Any] = {"commit": sha, "dirty": dirty, "resumed": [], "cpu": entry["cpu"],
                                "host": entry["host"], "pid": entry["pid"]}
        if after_trial is None:
            if planning_dtype is not None:
                code["planning_dtype"] = planning_dtype
        else:  # a run from before code.json: its start is unknown
            code["commit"] = code["dirty"] = code["cpu"] = code["host"] = code["pid"] = None
            if planned_before is not None:
                code["planning_dtype"] = planned_before
            code["resumed"].append(entry)
    else:
        code = read_json(path)  # RunFileError (one line) for a file that is not JSON
        if not isinstance(code.setdefault("resumed", []), list):
            raise RunFileError(f"{path}: not a code record (\"resumed\" is not a list)")
        if planned_before is not None and "planning_dtype" not in code and not any(
                "planning_dtype" in r for r in code["resumed"] if isinstance(r, dict)):
            code["planning_dtype"] = planned_before
        code["resumed"].append(entry)
    return code


def code_bytes(code: dict[str, Any]) -> bytes:
    """The contents of ``code.json`` holding ``code`` (:func:`code_record`)."""
    return json_bytes(code, indent=1)


def note_code(run_dir: Path, after_trial: int | None, repo: Path = REPO, *,
              planning_dtype: str | None = None, planned_before: str | None = None) -> None:
    """Write ``run_dir/code.json`` for a fresh run (``after_trial`` None), or add the code of a
    resume after ``after_trial`` to it (:func:`code_record`)."""
    code = code_record(run_dir, after_trial, repo, planning_dtype=planning_dtype,
                       planned_before=planned_before)
    write_file(run_dir / CODE_JSON, code_bytes(code))


def resume_changes(code: dict[str, Any], key: str) -> list[str]:
    """``["float32 after trial 11"]``: where a ``code.json``'s resumes changed ``key``
    (``planning_dtype`` with ``--resume --dtype``, ``cpu`` on another machine), in order; empty
    when it stayed one value throughout, or the start's is not known (a run started before
    code.json noted it)."""
    changes, current = [], code.get(key)
    for r in code.get("resumed") or []:
        value = r.get(key) if isinstance(r, dict) else None
        if value is not None and current is not None and value != current:
            changes.append(f"{value} after trial {r.get('after_trial')}")
        current = value or current
    return changes


_MATMUL_EXTENSIONS = (("amx_bf16", "AMX"), ("avx512_bf16", "AVX-512 BF16"),
                      ("avx512f", "AVX-512"), ("avx2", "AVX2"))
"""``/proc/cpuinfo`` flags that set a CPU's matmul speed, widest first, and their names."""


def cpu_model(cpuinfo: str | None = None) -> str | None:
    """The CPU's model name from ``/proc/cpuinfo`` (or the text ``cpuinfo``) with its family,
    model and widest matmul extension, ``AMD EPYC (family 25 model 1, AVX2)``: a cloud VM's
    name alone often does not tell one CPU generation, or planning speed, from another. Else
    what ``platform`` knows."""
    try:
        text = Path("/proc/cpuinfo").read_text() if cpuinfo is None else cpuinfo
    except OSError:
        text = ""
    fields: dict[str, str] = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
        if not line.strip() and fields:
            break  # the first processor's block is enough
    name = fields.get("model name")
    if not name:
        return platform.processor() or platform.machine() or None
    flags = set(fields.get("flags", "").split())
    kind = [f"family {fields['cpu family']} model {fields['model']}"] if (
        "cpu family" in fields and "model" in fields) else []
    kind += [label for flag, label in _MATMUL_EXTENSIONS if flag in flags][:1]
    return f"{name} ({', '.join(kind)})" if kind else name


def git_commit(repo: Path, exclude: Path | None = None) -> tuple[str | None, bool | None]:
    """HEAD of ``repo`` and whether its work tree differs from it, ignoring ``exclude`` (the
    records themselves); ``(None, None)`` outside a git repository."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True,
                              check=True).stdout.strip()

    try:
        sha = git("rev-parse", "HEAD")
        pathspec = ["--", "."]
        if exclude is not None:
            try:
                rel = exclude.resolve().relative_to(Path(git("rev-parse", "--show-toplevel")).resolve())
                pathspec.append(f":(exclude){rel.as_posix()}")
            except ValueError:  # records kept outside the repository
                pass
        dirty = bool(git("status", "--porcelain", *pathspec))
    except (OSError, subprocess.CalledProcessError):
        return None, None
    return sha, dirty
