"""The noisy TV's pull per trial, by model and planning reward: docs/exploration.md's figure.

``python -m tools.plot_noisy_tv docs/results/mountain_car_tv --out docs/noisy_tv.png`` draws,
per model, the percent of each trial's steps taken in the TV's band (``region_share`` of the
records' ``trials.csv``; mean over seeds, the band between the least and the most) for each
planning reward (none, the epistemic bonus, the total-variance bonus), beside what the random
first episode spent there, and below it how many seeds reached the goal in each trial.
"""
from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from pathlib import Path

from runs.rundir.trials import read_trials
from tools.record_figures import finish, parse


def reward_of(config: dict) -> str:
    """The planning reward a record's ``config.json`` names: ``none``, ``epistemic β=1``,
    ``variance β=10``."""
    planner = config.get("planner") or {}
    beta = float(planner.get("epistemic_bonus") or 0.0)
    if not beta:
        return "none"
    return f"{planner.get('bonus_kind') or 'epistemic'} β={beta:g}"


def read(record: Path) -> tuple[str, str, int, list[float], list[float]]:
    """``(model, reward, seed, shares, returns)`` of a record: ``shares[t]`` the percent of
    trial t's steps in the band (trial 0, random actions, first), ``returns[t]`` its return."""
    config = json.loads((record / "config.json").read_text())
    rows = read_trials(record / "trials.csv")
    if not rows or not all(r.get("region_share") for r in rows):
        raise ValueError(f"{record / 'trials.csv'}: no region_share in every row (a task "
                         "without a marked region, or a log from before the column)")
    return (str(config["model"]), reward_of(config), int(config["seed"]),
            [100 * float(r["region_share"]) for r in rows], [float(r["return"]) for r in rows])


def plot(records: Sequence[Path], out: Path, title: str) -> Path:
    """The figure of ``records`` (a column per model) written to ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    runs = [read(r) for r in records]
    models = sorted({m for m, *_ in runs})
    rewards = sorted({w for _, w, *_ in runs}, key=lambda w: (w != "none", w))
    fig, axes = plt.subplots(2, len(models), figsize=(6 * len(models), 6.5), sharex=True,
                             sharey="row", squeeze=False)
    for col, model in enumerate(models):
        top, bottom = axes[0][col], axes[1][col]
        mine = [r for r in runs if r[0] == model]
        random_share = statistics.mean(shares[0] for *_, shares, _ in mine)
        top.axhline(random_share, color="grey", ls="--", lw=1,
                    label=f"random actions (trial 0), {random_share:.1f}%")
        for i, reward in enumerate(rewards):
            group = [(shares, rets) for _, w, _, shares, rets in mine if w == reward]
            if not group:
                continue
            n = min(len(s) for s, _ in group)
            trials = list(range(1, n))
            per = [[shares[t] for shares, _ in group] for t in trials]
            top.plot(trials, [statistics.mean(v) for v in per], color=f"C{i}", lw=2,
                     label=f"{reward} ({len(group)} seeds)")
            top.fill_between(trials, [min(v) for v in per], [max(v) for v in per],
                             color=f"C{i}", alpha=0.15)
            # mountain car pays +100 at the goal and at most 0 elsewhere
            bottom.plot(trials, [sum(rets[t] > 0 for _, rets in group) for t in trials], "o-",
                        color=f"C{i}", lw=1.5, ms=4)
        top.set(title=model, ylabel="steps in the TV's band (%)")
        bottom.set(xlabel="trial", ylabel="seeds at the goal (return > 0)")
        bottom.yaxis.set_major_locator(MaxNLocator(integer=True))
    return finish(fig, axes[0][-1], out, title)


def main(argv: Sequence[str] | None = None) -> Path:
    p, records, out, title = parse("python -m tools.plot_noisy_tv", __doc__,
                                   "a folder of records (docs/results/mountain_car_tv)", argv)
    try:
        return plot(records, out, title)
    except ValueError as err:
        p.error(str(err))


if __name__ == "__main__":
    print(main())
