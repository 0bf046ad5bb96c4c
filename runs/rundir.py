"""A run directory: its file names, and reading and writing them, as data that may come from
anyone.

A run directory holds ``argv.json`` (the command line), ``config.json`` (every resolved
setting), ``code.json`` (the commit of its start and of each resume), ``trials.csv`` (a row per
finished trial, written as it ends), ``checkpoint.pt`` (after every trial, what ``--resume``
continues from) and ``learning_curve.png``. Every other module of ``runs`` names these files
through this one.

Run directories are passed around (to replay a model, to score it on other data, to continue
it), so nothing read from one may run code here: the JSON files are parsed as JSON and checked
for the shape their readers need, and ``checkpoint.pt`` holds only tensors, numbers, strings,
lists and dicts, which torch's weights-only unpickler loads without calling anything else.
Every problem is a :class:`RunFileError` whose message is one line naming the file; the
command lines print it and exit 2. torch is imported only by the checkpoint functions and
matplotlib only by the plot, so the record tools read run directories without either.
"""
from __future__ import annotations

import csv
import json
import os
import platform
import re
import subprocess
import time
import zipfile
from collections import OrderedDict
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

if TYPE_CHECKING:
    import torch

    from pets_torch.loop import TrialResult

ARGV = "argv.json"
"""The run's command line as given; what ``--resume`` re-resolves."""
CONFIG = "config.json"
"""Every resolved setting of the run (:meth:`runs.launch.settings.RunSettings.config`)."""
CODE_JSON = "code.json"
"""The code that ran it: ``commit`` and ``dirty`` of its start and, under ``resumed``,
``after_trial``, ``commit`` and ``dirty`` of each ``--resume``."""
TRIALS = "trials.csv"
"""One row per finished trial (:data:`TRIAL_COLUMNS`), flushed as the trial ends."""
CHECKPOINT = "checkpoint.pt"
"""Saved after every trial; what ``--resume`` continues from."""
LEARNING_CURVE = "learning_curve.png"
"""Return and best-so-far return per trial (:func:`plot_learning_curve`)."""

IGNORED_SETTINGS = ("device",)
"""Keys of ``config.json`` that say where a run ran, not what it ran: a record is replaced by
a run that differs only in them."""

TRIAL_COLUMNS = ("trial", "env_steps", "return", "model_loss", "holdout_mse", "train_s",
                 "plan_ms_per_step", "episode_s", "wall_s", "aleatoric", "epistemic",
                 "heldout_nll", "eval_return", "bound_gap", "at_bound")
"""The columns of :data:`TRIALS`, in order."""

PLAIN = "tensors, numbers, strings, lists and dicts"
"""What a checkpoint may hold, in words."""
CONVERT = "python -m runs.convert_checkpoint"
"""The command that turns a trusted checkpoint of an older version into one of today's."""


class RunFileError(ValueError):
    """A file of a run directory or record that is missing, malformed, or holds what it must
    not; the message is one line naming the file."""


def read_json(path: Path, kind: type = dict) -> Any:
    """The JSON value in ``path``, which must be a ``kind`` (``dict`` or ``list``);
    :class:`RunFileError` for a missing, unreadable or malformed file."""
    try:
        value = json.loads(Path(path).read_bytes())
    except OSError as err:
        raise RunFileError(f"{path}: cannot read it ({err.strerror or err})") from None
    except json.JSONDecodeError as err:
        raise RunFileError(f"{path}: not valid JSON ({err.msg} at line {err.lineno} "
                           f"column {err.colno})") from None
    except UnicodeDecodeError:
        raise RunFileError(f"{path}: not valid JSON (not UTF-8 text)") from None
    except RecursionError:  # a crafted file nested deeper than the parser's stack
        raise RunFileError(f"{path}: not valid JSON (nested too deeply)") from None
    if not isinstance(value, kind):
        raise RunFileError(f"{path}: holds a JSON {_json_type(value)} where a JSON "
                           f"{_json_type(kind())} belongs")
    return value


def read_argv(path: Path) -> list[str]:
    """A saved command line (``argv.json``, ``compare_argv.json``): a JSON list of strings."""
    argv = read_json(path, list)
    if not all(isinstance(a, str) for a in argv):
        raise RunFileError(f"{path}: not a command line (a JSON list of strings)")
    return argv


def read_config(path: Path) -> dict[str, Any]:
    """A run's ``config.json``: a JSON object naming its task and env, in today's names
    (:func:`upgrade_config`)."""
    config = upgrade_config(read_json(path, dict))
    for key in ("task", "env_id"):
        if not isinstance(config.get(key), str):
            raise RunFileError(f"{path}: not a run's config (no \"{key}\")")
    return config


RENAMED_MODEL_SETTINGS = {"inference_dtype": "planning_dtype"}
"""``model_config`` keys of older ``config.json`` files, and today's names of the same settings."""
ADDED_PLANNER_SETTINGS = {"init_std_scale": 1.0}
"""``planner.cem`` keys added since ``config.json`` files were first written, and the value
every run made before had."""

ADDED_MODEL_SETTINGS = {"ensemble": {"min_logvar_gap": 0.0},
                        "epinet": {"min_logvar_gap": 0.0, "num_bases": 1}}
"""``model_config`` keys added since, per model, and the value every run made before had."""


def upgrade_config(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` (a ``config.json``'s contents) with the settings an older file names otherwise
    under today's names (:data:`RENAMED_MODEL_SETTINGS`), each in its place, and the settings
    added since at the values it ran with (:data:`ADDED_PLANNER_SETTINGS`,
    :data:`ADDED_MODEL_SETTINGS`); the argument is
    left as it was. Every reader of a ``config.json`` goes through it, so an old run resumes,
    is reused and is compared as the settings it ran with."""
    planner = config.get("planner")
    if isinstance(planner, dict) and isinstance(planner.get("cem"), dict):
        cem = planner["cem"]
        if any(k not in cem for k in ADDED_PLANNER_SETTINGS):
            config = {**config, "planner": {**planner, "cem": {**ADDED_PLANNER_SETTINGS, **cem}}}
    model = config.get("model_config")
    if not isinstance(model, dict):
        return config
    added = ADDED_MODEL_SETTINGS.get(str(config.get("model")), {})
    if any(k not in model for k in added):
        model = {**added, **model}
        config = {**config, "model_config": model}
    renames = {old: new for old, new in RENAMED_MODEL_SETTINGS.items()
               if old in model and new not in model}
    if not renames:
        return config
    return {**config, "model_config": {renames.get(k, k): v for k, v in model.items()}}


def _json_type(value: Any) -> str:
    return {dict: "object", list: "list", str: "string", bool: "boolean",
            type(None): "null"}.get(type(value), "number")


# --- config.json, trials.csv, learning_curve.png ------------------------------------------------

def new_run_dir(root: Path, name: str) -> Path:
    """A fresh directory ``root/name`` (``name-2``, ``name-3``... if taken); never reuses one."""
    root.mkdir(parents=True, exist_ok=True)
    k = 1
    while True:
        path = root / (name if k == 1 else f"{name}-{k}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            k += 1


def jsonable(obj: Any) -> Any:
    """``obj`` with its dataclasses turned into dicts and tuples into lists: what ``json`` writes."""
    if is_dataclass(obj):
        return {k: jsonable(v) for k, v in asdict(cast(Any, obj)).items()}  # an instance, not a class
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    return obj


def write_config(run_dir: Path, config: dict[str, Any]) -> None:
    """``config.json``: every resolved setting of the run."""
    (run_dir / CONFIG).write_text(json.dumps(jsonable(config), indent=2) + "\n")


class TrialLog:
    """Appends one row per finished trial to ``trials.csv`` and flushes it at once.

    ``resume_after=k`` continues an existing file: rows after trial k (written after the last
    checkpoint) are dropped and ``wall_s`` goes on from the last kept row.
    """

    def __init__(self, run_dir: Path, resume_after: int | None = None) -> None:
        self.path = run_dir / TRIALS
        self.start = time.perf_counter()
        kept: list[dict[str, str]] = []
        if resume_after is not None:
            kept = [r for r in read_trials(self.path) if int(r["trial"]) <= resume_after]
            if kept:
                self.start -= float(kept[-1]["wall_s"])
        self.rows: list[dict[str, Any]] = list(kept)
        with self.path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(TRIAL_COLUMNS)
            w.writerows([[r.get(c, "") for c in TRIAL_COLUMNS] for r in kept])

    def __call__(self, r: TrialResult) -> None:
        fmt = lambda v, p=6: "" if v is None else f"{v:.{p}g}"  # noqa: E731
        row = {
            "trial": r.trial, "env_steps": r.env_steps, "return": fmt(r.ret, 8),
            "model_loss": fmt(r.model_loss), "holdout_mse": fmt(r.holdout_mse),
            "train_s": fmt(r.train_s, 4), "plan_ms_per_step": fmt(r.plan_ms_per_step, 4),
            "episode_s": fmt(r.episode_s, 4), "wall_s": f"{time.perf_counter() - self.start:.2f}",
            "aleatoric": fmt(r.aleatoric), "epistemic": fmt(r.epistemic),
            "heldout_nll": fmt(r.heldout_nll), "eval_return": fmt(r.eval_return, 8),
            "bound_gap": fmt(r.bound_gap), "at_bound": fmt(r.at_bound, 4),
        }
        self.rows.append(row)
        with self.path.open("a", newline="") as f:
            csv.writer(f).writerow([row[c] for c in TRIAL_COLUMNS])


def read_trials(path: Path) -> list[dict[str, str]]:
    """Rows of a ``trials.csv``."""
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def plot_learning_curve(run_dir: Path, title: str) -> Path:
    """``learning_curve.png``: return and best-so-far return per trial."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_trials(run_dir / TRIALS)
    trials = [int(r["trial"]) for r in rows]
    returns = [float(r["return"]) for r in rows]
    best = [max(returns[: i + 1]) for i in range(len(returns))]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(trials, returns, "o-", label="return")
    ax.plot(trials, best, "--", label="best so far")
    ax.set_xlabel("trial (0 = random actions)")
    ax.set_ylabel("return")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    out = run_dir / LEARNING_CURVE
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


# --- checkpoint.pt ------------------------------------------------------------------------------

def impurity(value: Any, where: str = "") -> str | None:
    """Where in ``value`` the first thing other than tensors, numbers, strings, None, lists,
    tuples and dicts (of string or integer keys) is, as ``model.params[2]: ndarray``; None when
    there is none. These are what torch's weights-only unpickler rebuilds without running code."""
    import torch

    if type(value) in (dict, OrderedDict):
        for key, item in value.items():
            if type(key) not in (str, int):
                return f"{where or 'the top level'}: a key of type {type(key).__name__}"
            found = impurity(item, f"{where}.{key}" if where else str(key))
            if found is not None:
                return found
        return None
    if type(value) in (list, tuple):
        for i, item in enumerate(value):
            found = impurity(item, f"{where}[{i}]")
            if found is not None:
                return found
        return None
    if type(value) in (torch.Tensor, bool, int, float, str, type(None)):
        return None
    return f"{where or 'the top level'}: {type(value).__module__}.{type(value).__qualname__}"


def save_checkpoint(state: dict[str, Any], path: Path) -> None:
    """Write ``state`` to ``path`` (a temporary file, then renamed: a kill during the save leaves
    the previous checkpoint intact); TypeError, before writing, if it holds anything but
    :data:`PLAIN`."""
    import torch

    found = impurity(state)
    if found is not None:
        raise TypeError(f"a checkpoint holds {PLAIN} only, so that loading one runs no code; "
                        f"this one holds {found}")
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path, map_location: "torch.device | str | None" = None) -> dict[str, Any]:
    """The checkpoint in ``path``, loaded by torch's weights-only unpickler: nothing in the file
    runs. :class:`RunFileError` for a file that holds anything but :data:`PLAIN` (the message
    says how to convert a trusted one of an older version), or that is not a checkpoint."""
    import torch

    try:
        with open(path, "rb") as f:
            archive = zipfile.is_zipfile(f)
    except OSError as err:
        raise RunFileError(f"{path}: cannot read it ({err.strerror or err})") from None
    if not archive:  # cut short (the zip's directory is at its end), or not a checkpoint at all
        raise RunFileError(f"{path}: not a readable checkpoint (not the zip archive torch.save "
                           "writes: cut short, or another file)")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # noqa: BLE001 - pickle, zip and EOF errors of a damaged file
        refused = re.search(r"GLOBAL ([\w.]+)", str(err))
        if refused is None:
            raise RunFileError(f"{path}: not a readable checkpoint ({type(err).__name__})") from None
        raise RunFileError(
            f"{path}: refused: it holds an object of {refused.group(1)}, and a checkpoint holds "
            f"{PLAIN} only (loading anything else can run code); if it is a checkpoint of an "
            f"older version from a source you trust, convert it: {CONVERT} {path.parent} "
            "--trust") from None
    if not isinstance(state, dict):
        raise RunFileError(f"{path}: not a checkpoint (it holds a {type(state).__name__})")
    return state


# --- code.json -------------------------------------------------------------------------------

REPO = Path(__file__).resolve().parent.parent
"""The checkout whose commit a run notes."""
RECORDS = Path("docs") / "results"
"""Where records are kept, relative to the checkout; not code, so a record does not make it dirty."""
PUBLISHED = REPO / "tests" / "data" / "published_pets.json"
"""The published PETS figures the reproductions and the report are held against."""


def note_code(run_dir: Path, after_trial: int | None, repo: Path = REPO, *,
              planning_dtype: str | None = None, planned_before: str | None = None) -> None:
    """Write ``run_dir/code.json`` for a fresh run (``after_trial`` None), or add the code of a
    resume after ``after_trial`` to it. Outside a git checkout the commit is null.
    ``planning_dtype``: that of the trials from here on (``--resume --dtype`` can change it);
    ``planned_before``: that of the trials so far, kept as the start's where code.json does not
    say it yet (a run started before it did)."""
    sha, dirty = git_commit(repo, exclude=repo / RECORDS)
    path = run_dir / CODE_JSON
    entry: dict[str, Any] = {"after_trial": after_trial, "commit": sha, "dirty": dirty,
                             "cpu": cpu_model()}
    if planning_dtype is not None:
        entry["planning_dtype"] = planning_dtype
    if after_trial is None or not path.is_file():
        code: dict[str, Any] = {"commit": sha, "dirty": dirty, "resumed": [], "cpu": entry["cpu"]}
        if after_trial is None:
            if planning_dtype is not None:
                code["planning_dtype"] = planning_dtype
        else:  # a run from before code.json: its start is unknown
            code["commit"] = code["dirty"] = code["cpu"] = None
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
    path.write_text(json.dumps(code, indent=1) + "\n")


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
