"""The report's plot per task: best return so far against trial, per model and preset."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from runs.curate.figures import best_so_far, groups
from runs.curate.records import Published, Record


def plot_task(task: str, records: Sequence[Record], fig: Published | None, path: Path) -> Path:
    """Best-so-far return vs trial per model: mean and min-max band over seeds up to the
    shortest run, each longer run on alone; the published figure as a horizontal line."""
    # matplotlib loads only when a plot is drawn: the report's modules import without it
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.ticker import MaxNLocator

    figure, ax = plt.subplots(figsize=(7, 4.5))
    for (_, model, preset), runs in groups(records).items():
        curves = [best_so_far(r) for r in runs if len(r.trial) > 1]
        if not curves:
            continue
        n = min(len(xs) for xs, _ in curves)
        arr = np.array([ys[:n] for _, ys in curves])
        x = np.asarray(curves[0][0][:n])
        line, = ax.plot(x, arr.mean(0), label=f"{model} ({preset}), mean of {len(curves)}")
        ax.fill_between(x, arr.min(0), arr.max(0), color=line.get_color(), alpha=0.2)
        longer = [(xs, ys) for xs, ys in curves if len(xs) > n]
        for i, (xs, ys) in enumerate(longer):  # past the shortest run a mean would jump
            ax.plot(xs[n - 1:], ys[n - 1:], ":", color=line.get_color(), alpha=0.7,
                    label=f"{model} ({preset}), single seeds past trial {x[-1]}" if i == 0 else None)
    if fig is not None:
        ax.axhline(fig.ret, color="black", ls="--", lw=1,
                   label=f"published: {fig.ret:g} in {fig.trials} trials")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("trial")
    ax.set_ylabel("best return so far (MPC trials)")
    ax.set_title(f"{task}: mean and min-max over seeds")
    ax.grid(alpha=0.3)
    ax.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path
