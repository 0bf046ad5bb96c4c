"""Run directories: resolved config, per-trial CSV written as trials end, learning-curve plot."""
from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any, cast

from pets_torch.loop import TrialResult

TRIAL_COLUMNS = ("trial", "env_steps", "return", "model_loss", "holdout_mse", "train_s",
                 "plan_ms_per_step", "episode_s", "wall_s", "aleatoric", "epistemic",
                 "heldout_nll", "eval_return", "bound_gap", "at_bound")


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
    if is_dataclass(obj):
        return {k: jsonable(v) for k, v in asdict(cast(Any, obj)).items()}  # an instance, not a class
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    return obj


def write_config(run_dir: Path, config: dict[str, Any]) -> None:
    """``config.json``: every resolved setting of the run."""
    (run_dir / "config.json").write_text(json.dumps(jsonable(config), indent=2) + "\n")


class TrialLog:
    """Appends one row per finished trial to ``trials.csv`` and flushes it at once.

    ``resume_after=k`` continues an existing file: rows after trial k (written after the last
    checkpoint) are dropped and ``wall_s`` goes on from the last kept row.
    """

    def __init__(self, run_dir: Path, resume_after: int | None = None) -> None:
        self.path = run_dir / "trials.csv"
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

    rows = read_trials(run_dir / "trials.csv")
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
    out = run_dir / "learning_curve.png"
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
