"""The tables and plots over a model's runs that ``runs.compare`` and ``runs.sweep`` write and
``runs.report`` shows: best and final return, trials and time to the target, costs; mean and
min-max over seeds. torch-free: it reads ``trials.csv`` only."""
from __future__ import annotations

import csv
import math
import statistics
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from runs.rundir.errors import RunFileError
from runs.rundir.json_files import read_json
from runs.rundir.names import CONFIG, TRIALS
from runs.rundir.png import save_figure
from runs.rundir.trials import read_trials


@dataclass(frozen=True)
class Summary:
    """One table row: a model's (and bonus's) runs, each metric's values over their seeds."""

    model: str
    seeds: int
    """Distinct seeds among the runs (:func:`run_seed`): two runs of one seed count once."""
    target: float
    """The return counted as reached."""
    metrics: dict[str, list[float]]
    """Values by metric, one per run that has one (``trials_to_*``: the runs that reached)."""
    runs: int
    """The runs, of which ``trials_to_*``'s ``reached`` counts those that reached."""

    def cells(self) -> dict[str, str]:
        """The row of ``summary.md``: model, seeds, then each metric's mean (min–max)."""
        return {"model": self.model, "seeds": str(self.seeds),
                **{m: _cell(self, m) for m in self.metrics}}


def summarise(model: str, runs: list[Path], target: float) -> dict[str, str]:
    """One row of ``summary.md``'s table (:meth:`Summary.cells`); ``runs.report`` shows it too."""
    return summary_values(model, runs, target).cells()


def summary_values(model: str, runs: list[Path], target: float,
                   trials: int | None = None) -> Summary:
    """One table row: best/final return, trials and wall time to target, costs; over each
    run's first ``trials`` MPC trials (None: all)."""
    best, final, reach, reach_s, wall, train, plan = [], [], [], [], [], [], []
    best_eval, eval_reach, region = [], [], []
    for run in runs:
        rows = first_rows(run, trials)
        mpc = rows[1:]
        share = region_pct(rows)
        if share is not None:
            region.append(share)
        rets = [float(r["return"]) for r in mpc]
        best.append(max(rets))
        final.append(rets[-1])
        evals = [(int(r["trial"]), float(r["eval_return"])) for r in mpc if r.get("eval_return")]
        if evals:
            best_eval.append(max(e for _, e in evals))
            hit_eval = next((t for t, e in evals if e >= target), None)
            if hit_eval is not None:
                eval_reach.append(float(hit_eval))
        hit = next((r for r in mpc if float(r["return"]) >= target), None)
        if hit is not None:
            reach.append(float(hit["trial"]))
            reach_s.append(float(hit["wall_s"]))
        wall.append(float(rows[-1]["wall_s"]))
        train.append(sum(float(r["train_s"]) for r in mpc))
        plan.append(statistics.mean(float(r["plan_ms_per_step"]) for r in mpc))
    # no target (a custom env without --target): no columns of reaching it
    reaching = math.isfinite(target)
    return Summary(model, len({run_seed(run) for run in runs}), target, {
        "best_return": best, "final_return": final,
        **({f"trials_to_{target:g}": reach, f"wall_s_to_{target:g}": reach_s} if reaching else {}),
        "wall_s": wall, "train_s": train, "plan_ms_per_step": plan,
        # evaluation episodes (``--eval-every``): planned without the epistemic bonus
        "best_eval_return": best_eval,
        **({f"eval_trials_to_{target:g}": eval_reach} if reaching else {}),
        # a task with a marked region (the noisy TV's band): the share of MPC steps there
        **({"region_pct": region} if region else {}),
    }, len(runs))


def first_rows(run: Path, trials: int | None) -> list[dict[str, str]]:
    """The rows of ``run``'s ``trials.csv`` up to MPC trial ``trials`` (None: all): a table
    over runs of N trials reads N of a reused run that went on further."""
    rows = read_trials(run / TRIALS)
    return rows if trials is None else rows[:trials + 1]


def run_seed(run: Path) -> int | str:
    """The seed in ``run``'s ``config.json``; where it has none, the resolved directory, so
    such a run counts as a seed of its own."""
    try:
        seed = read_json(run / CONFIG).get("seed")
    except RunFileError:
        seed = None
    return seed if isinstance(seed, int) else str(run.resolve())


def region_pct(rows: list[dict[str, str]]) -> float | None:
    """Percent of a run's MPC steps (trials 1 on) taken in its task's region, from each
    trial's ``region_share`` and its steps (``env_steps`` differences); None where the log has
    no share (a task without a region, or a log from before the column)."""
    steps = in_region = 0.0
    for before, row in zip(rows, rows[1:]):
        if not row.get("region_share"):
            return None
        n = int(row["env_steps"]) - int(before["env_steps"])
        steps += n
        in_region += n * float(row["region_share"])
    return 100 * in_region / steps if steps else None


STATS = ("mean", "std", "min", "max", "n")
"""The columns of ``summary.csv`` per metric; ``std`` is the sample standard deviation."""
DASH = "–"


def _number(value: float) -> str:
    return f"{value:.4f}".rstrip("0").rstrip(".")


def stats(values: list[float]) -> dict[str, str]:
    """``summary.csv``'s cells of one metric: empty where there is no value (``std``: fewer
    than two)."""
    if not values:
        return {"mean": "", "std": "", "min": "", "max": "", "n": "0"}
    return {"mean": _number(statistics.mean(values)),
            "std": _number(statistics.stdev(values)) if len(values) > 1 else "",
            "min": _number(min(values)), "max": _number(max(values)), "n": str(len(values))}


def spread(values: list[float]) -> str:
    """``summary.md``'s cell, as ``runs.report`` writes one: ``mean (min–max)``, the value
    alone for one run, ``–`` for none."""
    if not values:
        return DASH
    if len(values) == 1:
        return f"{values[0]:.1f}"
    return f"{statistics.mean(values):.1f} ({min(values):.1f}{DASH}{max(values):.1f})"


def _cell(row: Summary, metric: str) -> str:
    values = row.metrics[metric]
    if metric.startswith("trials_to_") or (metric.startswith("eval_trials_to_")
                                           and row.metrics["best_eval_return"]):
        return f"{spread(values)}, {len(values)}/{row.runs} reached"
    return spread(values)


def write_tables(out: Path, rows: list[Summary]) -> None:
    """``summary.csv`` (numbers: :data:`STATS` per metric) and ``summary.md`` (mean and
    min-max, the spread ``runs.report`` shows)."""
    metrics = list(rows[0].metrics)
    with (out / "summary.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["model", "seeds", *(f"{m}_{s}" for m in metrics for s in STATS)])
        for r in rows:
            cells = [stats(r.metrics[m]) for m in metrics]
            w.writerow([r.model, r.seeds, *(c[s] for c in cells for s in STATS)])
    cols = ["model", "seeds", *metrics]
    lines = [f"Mean over seeds (min{DASH}max); summary.csv has each column's mean, std, min, "
             "max and n. " + (f"Target return: {rows[0].target:g}."
                               if math.isfinite(rows[0].target) else "No target return."), "",
             "| " + " | ".join(cols) + " |", "|" + " --- |" * len(cols)]
    lines += ["| " + " | ".join(r.cells().values()) + " |" for r in rows]
    (out / "summary.md").write_text("\n".join(lines) + "\n")


def plot_curves(out: Path, runs: dict[str, list[Path]], title: str,
                trials: Mapping[str, int] | None = None) -> Path:
    """``learning_curves.png``: mean return per trial with the min-max band over seeds, each
    label's runs up to its ``trials`` (none given: all their trials)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, dirs in runs.items():
        logs = [first_rows(d, (trials or {}).get(label)) for d in dirs]
        curves = [[float(r["return"]) for r in rows] for rows in logs]
        n = min(len(c) for c in curves)
        arr = np.array([c[:n] for c in curves])
        x = np.arange(n)
        line, = ax.plot(x, arr.mean(0), label=f"{label} (mean of {len(dirs)})")
        ax.fill_between(x, arr.min(0), arr.max(0), alpha=0.2)
        evals = [{int(r["trial"]): float(r["eval_return"]) for r in rows if r.get("eval_return")}
                 for rows in logs]
        shared = sorted(set.intersection(*(set(e) for e in evals)))
        if shared:  # evaluation episodes, planned without the bonus
            ax.plot(shared, [statistics.mean(e[t] for e in evals) for t in shared], "o--",
                    color=line.get_color(), label=f"{label}, evaluation (no bonus)")
    return save_figure(fig, ax, out / "learning_curves.png", "trial (0 = random actions)",
                       "return", title)
