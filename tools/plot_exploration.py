"""Exploring and evaluation returns per trial of the records of one task, by model and seed:
docs/exploration.md's mountain-car figure.

``python -m tools.plot_exploration docs/results/mountain_car --out docs/mountain_car_value.png``
draws, per model, each seed's exploring return (line) and evaluation return (planned without
the bonus; markers) by trial, from the records' ``trials.csv``; ``--match TEXT`` keeps the
records whose name holds TEXT.
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from runs.rundir.trials import read_trials
from tools.record_figures import finish, parse


def read(record: Path) -> tuple[str, int, list[tuple[int, float, float | None]]]:
    """``(model, seed, [(trial, return, eval return or None)])`` of a record's MPC trials."""
    config = json.loads((record / "config.json").read_text())
    rows = [(int(r["trial"]), float(r["return"]),
             float(r["eval_return"]) if r.get("eval_return") else None)
            for r in read_trials(record / "trials.csv") if r["trial"] != "0"]
    return str(config["model"]), int(config["seed"]), rows


def plot(records: Sequence[Path], out: Path, title: str) -> Path:
    """The figure of ``records`` (one panel per model) written to ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = sorted(read(r) for r in records)
    models = sorted({m for m, _, _ in runs})
    fig, axes = plt.subplots(1, len(models), figsize=(6 * len(models), 4), sharey=True,
                             squeeze=False)
    for ax, model in zip(axes[0], models):
        for i, (_, seed, rows) in enumerate(r for r in runs if r[0] == model):
            color = f"C{i}"
            ax.plot([t for t, _, _ in rows], [r for _, r, _ in rows], color=color, lw=1,
                    alpha=0.6, label=f"seed {seed}, exploring")
            evals = [(t, e) for t, _, e in rows if e is not None]
            ax.plot([t for t, _ in evals], [e for _, e in evals], "o-", color=color, lw=2,
                    label=f"seed {seed}, evaluation")
        ax.axhline(0, color="grey", lw=0.5)
        ax.set(title=model, xlabel="trial", ylabel="return (above 0: the goal)")
    return finish(fig, axes[0][-1], out, title)


def main(argv: Sequence[str] | None = None) -> Path:
    _, records, out, title = parse("python -m tools.plot_exploration", __doc__,
                                   "a folder of records (docs/results/<task>)", argv)
    return plot(records, out, title)


if __name__ == "__main__":
    print(main())
