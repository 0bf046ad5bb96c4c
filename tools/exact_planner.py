"""``python -m tools.exact_planner``: CEM against iCEM planning with exact rollouts
(:class:`pets_torch.simulator_model.SimulatorModel`).

With the simulator as the model, a return is what the optimiser can find, nothing else: the
table compares optimiser settings free of model error. Each setting plans ``--episodes``
episodes of ``--steps`` steps (env seeds 0, 1, ...: for reacher3d, different goals) from the
same planner seed. One env step per candidate per planning step: keep the sizes small.

A setting is ``cem`` or ``icem`` (the iCEM fields of ``pets_torch.cem.ICEM_SETTINGS``), then
optional ``:beta=B`` (noise exponent), ``:scale=S`` (initial std, times ``(high - low) / 4``),
``:pop=N`` (the first iteration's candidates, elites in the same proportion as
``--population`` and ``--elites``, rounded down as the launchers' (the CEM config's
``elite_fraction``); e.g. half of CEM's, as the fast presets' iCEM) and
``:clip`` (clip the noise at 2 std instead of the planner's truncation, the sampler iCEM used
before; for comparison only). Example::

    nice -n 10 .venv/bin/python -m tools.exact_planner --task cartpole --steps 100 \\
        --settings cem cem:clip icem:beta=2 icem:beta=2:clip

Prints one markdown row per setting (the tables of ``docs/benchmarks.md``).
"""
from __future__ import annotations

import argparse
import contextlib
import statistics
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace

import torch

import pets_torch.cem as cem_module
from pets_torch.cem import CEMConfig, colored_noise, with_optimizer
from pets_torch.mpc import MPCPlanner, PlannerConfig
from pets_torch.simulator_model import SimulatorModel
from pets_torch.tasks import make_task


@dataclass(frozen=True)
class Setting:
    """One row of the table."""

    label: str
    """The setting as given on the command line."""
    cem: CEMConfig
    """The optimiser, population, iterations and initial std scale from the command line."""
    clip: bool
    """Clip the noise at 2 std instead of truncating it."""


def parse_setting(text: str, base: CEMConfig) -> Setting:
    """``cem|icem[:beta=B][:scale=S][:pop=N][:clip]`` -> :class:`Setting` on ``base``'s sizes."""
    name, *opts = text.split(":")
    cfg = with_optimizer(base, name)
    clip = False
    for opt in opts:
        key, _, value = opt.partition("=")
        if key == "beta":
            cfg = replace(cfg, noise_beta=float(value))
        elif key == "scale":
            cfg = replace(cfg, init_std_scale=float(value))
        elif key == "pop":
            cfg = replace(cfg, population=int(value))
        elif key == "clip":
            clip = True
        else:
            raise ValueError(f"unknown option {opt!r} in setting {text!r}")
    return Setting(text, cfg, clip)


def clipped_noise(num: int, horizon: int, act_dim: int, beta: float,
                  generator: torch.Generator, device: torch.device) -> torch.Tensor:
    """The former iCEM sampler: coloured (beta > 0) or white noise clipped at +-2."""
    if beta == 0:
        return torch.randn((num, horizon, act_dim), generator=generator, device=device).clamp_(-2, 2)
    return colored_noise(num, horizon, act_dim, beta, generator, device).clamp_(-2, 2)


@contextlib.contextmanager
def sampler(clip: bool) -> Iterator[None]:
    """Within the block, the planner draws its noise clipped (``clip``) or truncated."""
    original = cem_module.truncated_colored_noise
    if clip:
        cem_module.truncated_colored_noise = clipped_noise
    try:
        yield
    finally:
        cem_module.truncated_colored_noise = original


def run_setting(task_name: str, setting: Setting, horizon: int, steps: int, episodes: int,
                replan_every: int, seed: int) -> tuple[list[float], float]:
    """Returns of ``episodes`` episodes planned with exact rollouts, and the seconds taken."""
    task = make_task(task_name)
    model = SimulatorModel(task)
    cfg = PlannerConfig(horizon=horizon, num_particles=1, propagation="expectation",
                        cem=setting.cem, replan_every=replan_every)
    planner = MPCPlanner(task, model, cfg, torch.Generator().manual_seed(seed))
    env = task.make_env()
    returns = []
    start = time.perf_counter()
    with sampler(setting.clip):
        for episode in range(episodes):
            obs, _ = env.reset(seed=episode)
            planner.reset()
            total = 0.0
            for _ in range(steps):
                obs, reward, terminated, truncated, _ = env.step(planner.act(obs))
                total += float(reward)
                if terminated or truncated:
                    break
            returns.append(total)
    env.close()
    model.close()
    return returns, time.perf_counter() - start


def main(argv: Sequence[str] | None = None) -> None:
    """Plan each setting's episodes and print the table."""
    parser = argparse.ArgumentParser(prog="python -m tools.exact_planner",
                                     description="CEM against iCEM planning with exact rollouts")
    parser.add_argument("--task", default="cartpole", help="a MuJoCo task (default cartpole)")
    parser.add_argument("--settings", nargs="+", default=["cem", "cem:clip", "icem:beta=2",
                                                          "icem:beta=2:clip"],
                        help="rows: cem|icem[:beta=B][:scale=S][:pop=N][:clip]")
    parser.add_argument("--horizon", type=int, default=25, help="plan length (default 25)")
    parser.add_argument("--population", type=int, default=50, help="candidates (default 50)")
    parser.add_argument("--elites", type=int, default=5, help="elites (default 5)")
    parser.add_argument("--iterations", type=int, default=3, help="CEM iterations (default 3)")
    parser.add_argument("--steps", type=int, default=100, help="steps per episode (default 100)")
    parser.add_argument("--episodes", type=int, default=2, help="episodes per row (default 2)")
    parser.add_argument("--replan-every", type=int, default=1, help="default 1 (PETS)")
    parser.add_argument("--seed", type=int, default=0, help="planner seed (default 0)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    # --elites as a share: CEMConfig keeps exactly --elites of --population, and that share of N
    base = CEMConfig(population=args.population, elite_fraction=args.elites / args.population,
                     iterations=args.iterations)
    print(f"task {args.task}, horizon {args.horizon}, population {args.population}, elites "
          f"{args.elites}, iterations {args.iterations}, {args.episodes} x {args.steps} steps, "
          f"replan every {args.replan_every}, planner seed {args.seed}")
    print("| setting | optimiser | beta | init std scale | noise | samples per plan | "
          "returns | mean | seconds |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for text in args.settings:
        s = parse_setting(text, base)
        returns, seconds = run_setting(args.task, s, args.horizon, args.steps, args.episodes,
                                       args.replan_every, args.seed)
        shown = ", ".join(f"{r:.1f}" for r in returns)
        print(f"| `{s.label}` | {s.cem.optimizer} | {s.cem.noise_beta:g} | {s.cem.init_std_scale:g} | "
              f"{'clipped' if s.clip else 'truncated'} | {s.cem.samples_per_plan()} | {shown} | "
              f"{statistics.mean(returns):.1f} | {seconds:.0f} |", flush=True)


if __name__ == "__main__":
    main()
