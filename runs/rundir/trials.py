"""A run's ``trials.csv`` (the trial log: written as each trial ends, read back, checked against
the checkpoint on a resume) and ``learning_curve.png``, drawn from it. matplotlib is imported
only by the plot."""
from __future__ import annotations

import csv
import io
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from runs.rundir.atomic import write_file
from runs.rundir.errors import RunFileError
from runs.rundir.names import CHECKPOINT, LEARNING_CURVE, TRIALS
from runs.rundir.png import save_figure

if TYPE_CHECKING:
    from pets_torch.loop import TrialResult

TRIAL_COLUMNS = ("trial", "env_steps", "return", "model_loss", "holdout_mse", "train_s",
                 "plan_ms_per_step", "episode_s", "wall_s", "aleatoric", "epistemic",
                 "heldout_nll", "eval_return", "bound_gap", "at_bound", "value_mse",
                 "region_share")
"""The columns of :data:`runs.rundir.names.TRIALS`, in order; a file written before the last
ones existed is read, and resumed, with them blank."""


class TrialLog:
    """``trials.csv``: one row per finished trial, the whole file rewritten as each trial ends
    (:func:`write_file`), so that a kill leaves it with every row or without the last, never
    with half of one.

    ``rows``: those kept from an earlier process (:func:`resumable_trials`); ``wall_s`` goes on
    from the last of them. Nothing is written until a trial ends: the caller writes
    :meth:`contents` where it sets up the run directory.
    """

    def __init__(self, run_dir: Path, rows: Sequence[Mapping[str, str]] = ()) -> None:
        self.path = run_dir / TRIALS
        self.rows: list[dict[str, Any]] = [dict(r) for r in rows]
        wall = self.rows[-1].get("wall_s") if self.rows else None
        self.start = time.perf_counter() - (float(wall) if wall else 0.0)

    def contents(self, rows: Sequence[Mapping[str, Any]] | None = None) -> bytes:
        """The file holding ``rows`` (its own when None) in :data:`TRIAL_COLUMNS`."""
        out = io.StringIO()
        w = csv.writer(out)
        w.writerow(TRIAL_COLUMNS)
        w.writerows([[r.get(c, "") for c in TRIAL_COLUMNS]
                     for r in (self.rows if rows is None else rows)])
        return out.getvalue().encode()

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
            "value_mse": fmt(r.value_mse), "region_share": fmt(r.region_share, 4),
        }
        write_file(self.path, self.contents([*self.rows, row]))
        self.rows.append(row)


_INT_COLUMNS = ("trial", "env_steps")


def _row_problem(header: Sequence[str], fields: Sequence[str], trial: int) -> str | None:
    """Why ``fields`` is not the row of ``trial`` under ``header``, or None: a row cut short
    or run on, a cell that is not a number, a return that is missing or not finite, or another
    trial's number."""
    if len(fields) != len(header):
        return f"{len(fields)} fields where the header has {len(header)}"
    for name, value in zip(header, fields):
        try:
            if name in _INT_COLUMNS:
                int(value)
            elif value:
                float(value)
        except ValueError:
            return f"{name} is {value[:20]!r}, not a number"
    if "return" in header:
        ret = fields[list(header).index("return")]
        if not ret:
            return "no return"
        if not math.isfinite(float(ret)):
            return f"return is {ret}, not a finite number"
    got = fields[list(header).index("trial")]
    return None if int(got) == trial else f"trial {got}"


def _trial_text(path: Path, missing: str) -> str:
    """The text of the trial log ``path``; :class:`RunFileError` naming it, with ``missing``
    where it does not exist."""
    try:
        return path.read_bytes().decode()
    except FileNotFoundError:
        raise RunFileError(f"{path}: {missing}") from None
    except OSError as err:
        raise RunFileError(f"{path}: cannot read it ({err.strerror or err})") from None
    except UnicodeDecodeError:
        raise RunFileError(f"{path}: not a trial log (not UTF-8 text)") from None


def _count(n: int, what: str) -> str:
    return f"{n} {what}" + ("" if n == 1 else "s")


def resumable_trials(run_dir: Path, after: int | None,
                     env_steps: int | None = None) -> tuple[list[dict[str, str]], str | None]:
    """The rows of ``run_dir``'s ``trials.csv`` that a resume keeps, trials 0 to ``after``
    (the checkpoint's trial; None: no checkpoint, nothing kept), and a line naming the rows
    dropped beyond them (None when there are none): written after the last checkpoint, or cut
    short by a kill while an older version appended them. :class:`RunFileError` (one line) when
    the rows and the checkpoint disagree otherwise: a row of those trials missing, malformed or
    cut short, or trial ``after``'s ``env_steps`` other than the checkpoint's buffer holds
    (``env_steps``)."""
    path = run_dir / TRIALS
    if after is None:
        return [], None
    vouched = f"{CHECKPOINT} is after trial {after}"
    text = _trial_text(path, f"missing, but {vouched}")
    complete = text[: text.rfind("\n") + 1]  # a last line without its newline was cut short
    cut = complete != text
    lines = list(csv.reader(io.StringIO(complete)))
    if not lines:
        raise RunFileError(f"{path}: no header row, but {vouched}")
    header, body = lines[0], lines[1:]
    unknown = [c for c in header if c not in TRIAL_COLUMNS]
    if unknown or len(set(header)) != len(header) or "trial" not in header:
        raise RunFileError(f"{path}: not a trial log (its header is {','.join(header)[:80]})")
    rows: list[dict[str, str]] = []
    for trial in range(after + 1):
        if trial >= len(body):
            held = (f"trials 0-{len(body) - 1}" if len(body) > 1 else "trial 0 only" if body
                    else "no trial")
            also = ", then a row cut short" if cut else ""
            raise RunFileError(f"{path}: holds {held}{also}, but {vouched}")
        problem = _row_problem(header, body[trial], trial)
        if problem is not None:
            raise RunFileError(f"{path}: line {trial + 2} is not the row of trial {trial} "
                               f"({problem}), but {vouched}")
        rows.append(dict(zip(header, body[trial])))
    if env_steps is not None and "env_steps" in header and int(rows[-1]["env_steps"]) != env_steps:
        raise RunFileError(f"{path}: trial {after} ended at {rows[-1]['env_steps']} env steps, "
                           f"but {CHECKPOINT} holds {env_steps} transitions")
    extra = len(body) - (after + 1)
    if not extra and not cut:
        return rows, None
    dropped = (_count(extra, "row") + (", the last cut short" if cut else "") if extra
               else "a row cut short")
    return rows, (f"{path}: dropped {dropped} after trial {after}, the last one in "
                  f"{CHECKPOINT}; trial {after + 1} runs again")


def read_trials(path: Path) -> list[dict[str, str]]:
    """The rows of a ``trials.csv``, checked as data from outside: every reader (the report,
    a resume, compare, quality, the plots) reads a trial log through this.
    :class:`RunFileError`, one line naming the file and the line at fault, where the file is
    not a trial log (no ``trial`` or ``return`` column, an unknown or repeated column), or a
    row is not trial 0, 1, 2, ... in turn (a trial number repeated or missing), is cut short
    or runs on, holds a cell that is not a number, or has a return that is missing or not
    finite."""
    header, rows = read_trial_table(path)
    return rows if header else []


def read_trial_table(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """The header (empty for an empty file) and the checked rows of a ``trials.csv``
    (:func:`read_trials` says what is checked)."""
    text = _trial_text(path, "missing")
    lines = list(csv.reader(io.StringIO(text)))
    if not lines:
        return [], []
    header, body = lines[0], lines[1:]
    unknown = [c for c in header if c not in TRIAL_COLUMNS]
    if (unknown or len(set(header)) != len(header) or "trial" not in header
            or "return" not in header):
        raise RunFileError(f"{path}: not a trial log (its header is {','.join(header)[:80]})")
    if text and not text.endswith("\n"):
        raise RunFileError(f"{path}: line {len(lines)} is cut short (no newline at its end)")
    rows: list[dict[str, str]] = []
    for trial, fields in enumerate(body):
        problem = _row_problem(header, fields, trial)
        if problem is not None:
            raise RunFileError(f"{path}: line {trial + 2} is not the row of trial {trial} "
                               f"({problem})")
        rows.append(dict(zip(header, fields)))
    return header, rows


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
    return save_figure(fig, ax, run_dir / LEARNING_CURVE, "trial (0 = random actions)", "return",
                       title)
