"""``python -m tools.index_spread_cost``: what the plan score over the epistemic indices
(``--index-spread-weight``, docs/design.md section 11.5) costs per plan, against PETS's mean.

Two planners of the same fitted model (``runs.bench``'s: a fit on 256 random transitions, every
CEM iteration run, planning from the zero observation), one at weight 0 and one at ``KAPPA``,
plan in turn, ``REPEATS`` times each after a warm-up, and the medians and their ratio are
printed; then the same for one scoring of a fixed population (the plan's first iteration),
where the two differ only in the score, not in which candidates CEM goes on to sample. Taking
turns in one process puts both under the same load, so the ratio holds where the absolute
times do not.

``python -m tools.index_spread_cost [TASK [MODEL [KAPPA [REPEATS]]]] [--bonus BETA]``,
defaults ``cartpole ensemble -1 20``; one torch thread, XLA on one thread. ``--bonus BETA`` also
times, the same way, a planner with the per-step epistemic bonus ``BETA`` (weight 0) against
weight 0 without it: what the other form of the bonus costs per plan. The planning dtype is the
preset's as ``--dtype auto`` makes it (float32 where the CPU has no bfloat16 matmuls).
"""
from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import torch

from pets_torch.mpc import MPCPlanner
from runs.launch.models import use_cpu_threads
from runs.launch.presets import get_preset, on_device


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


def plan_ms(task: str, model: str, kappa: float, repeats: int,
            bonus: float | None = None) -> dict[str, tuple[float, float]]:
    """Median ms at weight 0 and at ``kappa`` of a plan and of one scoring of a population;
    with ``bonus``, also of a plan at weight 0 and one with that per-step bonus."""
    from runs.bench import fitted_planner  # after the threads are set

    # as --dtype auto plans: a bfloat16 preset in float32 where the CPU would emulate it
    preset = on_device(get_preset(task, "fast"), "cpu")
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

    times = {"plan": _in_turn((plan(mpcs[0]), plan(mpcs[1])), repeats),
             "scoring": _in_turn((score(mpcs[0]), score(mpcs[1])), 5 * repeats)}
    if bonus is not None:
        bonused = fitted_planner(model, task, preset, replace(planner, epistemic_bonus=bonus),
                                 "cpu")[2]
        times[f"plan with bonus {bonus:g}"] = _in_turn((plan(mpcs[0]), plan(bonused)), repeats)
    return times


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m tools.index_spread_cost",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("task", nargs="?", default="cartpole")
    p.add_argument("model", nargs="?", default="ensemble")
    p.add_argument("kappa", nargs="?", type=float, default=-1.0)
    p.add_argument("repeats", nargs="?", type=int, default=20)
    p.add_argument("--bonus", type=float, default=None, metavar="BETA")
    args = p.parse_args(argv)
    use_cpu_threads(1, xla_too=True)
    times = plan_ms(args.task, args.model, args.kappa, args.repeats, args.bonus)
    for what, (plain, other) in times.items():
        with_what = what.removeprefix("plan ") if what.startswith("plan with") else f"at {args.kappa:g}"
        kind = "plan" if what.startswith("plan") else what
        print(f"{args.task} {args.model}, one {kind}: {plain:.2f} ms at weight 0, {other:.2f} ms "
              f"{with_what}: ratio {other / plain:.3f}")


if __name__ == "__main__":
    main()
