"""``python -m tools.index_spread_cost``: what the plan score over the epistemic indices
(``--index-spread-weight``, docs/design.md section 11.5) costs per plan, against PETS's mean.

Two planners of the same fitted model (``runs.bench``'s: a fit on 256 random transitions, every
CEM iteration run, planning from the zero observation), one at weight 0 and one at ``KAPPA``,
plan in turn, ``REPEATS`` times each after a warm-up, and the medians and their ratio are
printed; then the same for one scoring of a fixed population (the plan's first iteration),
where the two differ only in the score, not in which candidates CEM goes on to sample. Taking
turns in one process puts both under the same load, so the ratio holds where the absolute
times do not.

``python -m tools.index_spread_cost [TASK [MODEL [KAPPA [REPEATS]]]]``, defaults ``cartpole
ensemble -1 20``; one torch thread, XLA on one thread.
"""
from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import torch

from pets_torch.mpc import MPCPlanner
from runs.launch.models import use_cpu_threads
from runs.launch.presets import get_preset


def _in_turn(calls: tuple[Callable[[], object], Callable[[], object]],
             repeats: int) -> tuple[float, float]:
    """Median ms of each of two calls made in turn ``repeats`` times after two rounds of
    warm-up, each first in every other round, so that a drift in load favours neither."""
    times: tuple[list[float], list[float]] = ([], [])
    pair = ((calls[0], times[0]), (calls[1], times[1]))
    for i in range(repeats + 2):
        for call, out in pair if i % 2 else pair[::-1]:
            t0 = time.perf_counter()
            call()
            if i >= 2:
                out.append(1000 * (time.perf_counter() - t0))
    return statistics.median(times[0]), statistics.median(times[1])


def plan_ms(task: str, model: str, kappa: float, repeats: int) -> dict[str, tuple[float, float]]:
    """Median ms at weight 0 and at ``kappa`` of a plan and of one scoring of a population."""
    from runs.bench import fitted_planner  # after the threads are set

    preset = get_preset(task, "fast")
    planner = replace(preset.planner, replan_every=1, cem=replace(preset.planner.cem,
                                                                  min_variance=0.0))
    plain = fitted_planner(model, task, preset, planner, "cpu")
    spread = fitted_planner(model, task, preset, replace(planner, index_spread_weight=kappa),
                            "cpu")
    mpcs = (plain[2], spread[2])
    obs = torch.zeros(plain[0].obs_dim)
    low, high = plain[0].action_bounds()
    g = torch.Generator().manual_seed(0)
    shape = (planner.cem.population, planner.horizon, plain[0].act_dim)
    population = low + torch.rand(shape, generator=g) * (high - low)

    def plan(mpc: MPCPlanner) -> Callable[[], object]:
        def call() -> object:
            mpc.reset()  # every plan from the same start, not warm-started by the last
            return mpc.act(plain[3])
        return call

    def score(mpc: MPCPlanner) -> Callable[[], object]:
        return lambda: torch.inference_mode()(mpc.cost)(obs, population)

    return {"plan": _in_turn((plan(mpcs[0]), plan(mpcs[1])), repeats),
            "scoring": _in_turn((score(mpcs[0]), score(mpcs[1])), 5 * repeats)}


def main(argv: Sequence[str] | None = None) -> None:
    args = list(sys.argv[1:] if argv is None else argv)
    task, model = (args + ["cartpole", "ensemble"][len(args):])[:2]
    kappa = float(args[2]) if len(args) > 2 else -1.0
    repeats = int(args[3]) if len(args) > 3 else 20
    use_cpu_threads(1, xla_too=True)
    for what, (plain, spread) in plan_ms(task, model, kappa, repeats).items():
        print(f"{task} {model}, one {what}: {plain:.2f} ms at weight 0, {spread:.2f} ms at "
              f"{kappa:g}: ratio {spread / plain:.3f}")


if __name__ == "__main__":
    main()
