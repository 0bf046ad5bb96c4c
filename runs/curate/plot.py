"""The report's plot per task: best return so far against trial, per model and preset."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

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
    return _finish(figure, ax, fig, list(records), f"{task}: mean and min-max over seeds", path)


def provenance_line(records: Sequence[Record]) -> str:
    """``recorded 2026-12-21 to 2026-12-24, commits 29f111d..46bb788, on AMD EPYC (Zen 4)``:
    when and by which code and CPUs ``records`` were made (a resume's commits included)."""
    dates = sorted(r.meta.date[:10] for r in records)
    ordered = sorted(records, key=lambda r: r.meta.date)
    commits = [c[:7] for r in ordered for c in (r.meta.commit, *r.meta.resumed_with) if c]
    span = (dates[0] if dates[0] == dates[-1] else f"{dates[0]} to {dates[-1]}")
    code = ("" if not commits else f", commit {commits[0]}" if len(set(commits)) == 1
            else f", commits {commits[0]}..{commits[-1]}")
    cpus = sorted({r.cpu for r in records} | {c for r in records for c in r.meta.cpu_changes})
    return f"recorded {span}{code}, on {'; '.join(cpus)}"


def plot_headline(task: str, rows: Mapping[str, Sequence[Record]], trials: int,
                  fig: Published | None, path: Path) -> Path:
    """A task's headline figure: per model, the mean best return so far over its seeds up to
    ``trials`` with its 95% interval as a band (min-max with fewer than three seeds), the
    published figure as a line; the legend beside the axes and the records' dates, commits
    and CPUs under them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from runs.curate.stats import MIN_RUNS, curve_band

    figure, ax = plt.subplots(figsize=(9, 4.5))
    everyone: list[Record] = []
    for model, runs in rows.items():
        curves = [best_so_far(r)[1][:trials] for r in runs]
        if not curves:
            continue
        everyone += runs
        mean, lo, hi = curve_band(np.array(curves))
        x = np.arange(1, trials + 1)
        band = "95% t-interval" if len(curves) >= MIN_RUNS else "min-max"
        line, = ax.plot(x, mean, label=f"{model}: mean of {len(curves)} seeds")
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2,
                        label=f"{model}: {band} over seeds")
    ax.set_xlim(1, trials)
    return _finish(figure, ax, fig, everyone,
                   f"{task}: today's defaults, best return so far over seeds", path)


def _finish(figure: Any, ax: Any, fig: Published | None, records: Sequence[Record], title: str,
            path: Path) -> Path:
    """The report's figures alike: the published figure as a dashed line, integer trials, the
    legend beside the axes, the records' dates, commits and CPUs under them; saved to
    ``path``."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    if fig is not None:
        ax.axhline(fig.ret, color="black", ls="--", lw=1,
                   label=f"published: {fig.ret:g} in {fig.trials} trials")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("trial")
    ax.set_ylabel("best return so far (MPC trials)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0, fontsize=8)
    if records:
        figure.text(0.01, 0.01, provenance_line(records), fontsize=7, color="0.3")
    figure.tight_layout(rect=(0, 0.04, 1, 1))
    figure.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(figure)
    return path
