"""Paired differences of ``runs.evaluate`` variants against each run's own planner.

``python -m tools.replan_pairs EVAL.json ...`` reads the ``--out`` files of ``runs.evaluate``
(one per run directory, every file with the same variants, episodes and seed) and prints, per
variant and per model (and all models together), the mean over runs of the variant's mean
return minus the run's own planner's on the same resets, with the Student-t interval over the
runs (:func:`runs.curate.stats.mean_interval` of the per-run differences), and how many of the runs it raised. A run is
the unit: its episodes share a model, so they are not independent draws of the effect.
"""
from __future__ import annotations

import argparse
import json
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from runs.curate.stats import mean_interval


@dataclass(frozen=True)
class Replan:
    """One ``runs.evaluate`` file: a run's model replanned by several planners."""

    run: str
    """The run directory's name."""
    model: str
    """``ensemble``, ``epinet``, ...: the name's second part."""
    returns: dict[str, tuple[float, ...]]
    """Per planner label (``run``, ``kappa=-1``, ...), its episodes' returns in reset order."""
    ms_per_step: dict[str, float]
    """Per planner label, its mean planning time per step."""


def read_replan(path: Path) -> Replan:
    """A ``runs.evaluate --out`` file; ValueError naming it when it has no ``run`` planner."""
    data = json.loads(path.read_text())
    run = Path(data["run_dir"]).name
    results = {r["planner"]: r for r in data["results"]}
    if "run" not in results:
        raise ValueError(f"{path}: no results of the run's own planner")
    lengths = {len(r["returns"]) for r in results.values()}
    if len(lengths) != 1:
        raise ValueError(f"{path}: its planners played different numbers of episodes")
    return Replan(run, run.split("-")[1], {k: tuple(r["returns"]) for k, r in results.items()},
                  {k: float(r["ms_per_step"]) for k, r in results.items()})


def gain(replan: Replan, variant: str) -> float:
    """Mean over the episodes of the variant's return minus the run planner's, reset by reset."""
    pairs = zip(replan.returns[variant], replan.returns["run"], strict=True)
    return statistics.mean(v - r for v, r in pairs)


def table(replans: Sequence[Replan]) -> str:
    """Markdown, one row per variant and model group: the paired difference and its interval."""
    variants = [k for k in replans[0].returns if k != "run"]
    for r in replans:
        if [k for k in r.returns if k != "run"] != variants:
            raise ValueError(f"{r.run}: variants {list(r.returns)} differ from "
                             f"{replans[0].run}'s")
    models = sorted({r.model for r in replans})
    lines = ["| variant | models | runs | mean gain over the run's planner | 95% t interval "
             "| runs raised | planning time vs run |",
             "| --- | --- | ---: | ---: | --- | ---: | ---: |"]
    for variant in variants:
        for group in [*([m] for m in models), *([models] if len(models) > 1 else [])]:
            chosen = [r for r in replans if r.model in group]
            gains = [gain(r, variant) for r in chosen]
            est = mean_interval(gains)
            interval = f"[{est.lo:+.1f}, {est.hi:+.1f}]" if est.has_interval else "–"
            raised = sum(g > 0 for g in gains)
            time = statistics.mean(r.ms_per_step[variant] / r.ms_per_step["run"] for r in chosen)
            lines.append(f"| {variant} | {', '.join(group)} | {len(chosen)} | {est.point:+.1f} | "
                         f"{interval} | {raised} of {len(chosen)} | {time:.2f} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> str:
    p = argparse.ArgumentParser(prog="python -m tools.replan_pairs",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("files", nargs="+", type=Path, metavar="EVAL.json")
    args = p.parse_args(argv)
    try:
        out = table([read_replan(f) for f in args.files])
    except (OSError, ValueError, KeyError) as err:
        p.error(str(err))
    print(out)
    return out


if __name__ == "__main__":
    main()
