"""``python -m runs.bench``: milliseconds per MPC action and the share of the machine's matmul
throughput the planner achieves, both measured in this one run.

FLOPs per action = (network passes) x 2 * sum(in * out over layers), with passes =
population x particles x horizon x CEM iterations (x B under ``expectation`` for the ensemble).
The peak is the GFLOP/s of a large square matmul in the same dtype, timed here just before.
"""
from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

import numpy as np
import torch

from pets_torch.mpc import MPCPlanner
from pets_torch.tasks import make_task
from runs.cli import CleanParser, make_model
from runs.presets import PRESET_NAMES, get_preset
from pets_torch.loop import Streams


def matmul_gflops(dtype: torch.dtype, n: int = 2048, repeats: int = 10) -> float:
    """Throughput of an ``n x n`` matmul in ``dtype`` on this machine, GFLOP/s."""
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    for _ in range(2):
        a @ b
    t0 = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2 * n**3 * repeats / (time.perf_counter() - t0) / 1e9


def mlp_flops(sizes: list[int]) -> int:
    """FLOPs of one pass of an MLP with layer sizes ``[in, h1, ..., out]``."""
    return 2 * sum(i * o for i, o in zip(sizes[:-1], sizes[1:]))


def time_actions(planner: MPCPlanner, obs: np.ndarray, warmup: int, repeats: int) -> float:
    """Median seconds per ``planner.act``."""
    for _ in range(warmup):
        planner.act(obs)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        planner.act(obs)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_ensemble(task_name: str, preset_name: str, repeats: int) -> dict[str, float]:
    """Time one MPC action of the ensemble under a preset; returns the figures."""
    task = make_task(task_name)
    preset = get_preset(task_name, preset_name)
    cem = replace(preset.planner.cem, min_variance=0.0)  # always run every iteration
    planner_cfg = replace(preset.planner, cem=cem)
    streams = Streams.from_seed(0)
    model = make_model("ensemble", task, preset, streams, "cpu")
    model.normalizer.fit(torch.randn(1000, task.model_in_dim))
    planner = MPCPlanner(task, model, planner_cfg, streams.plan)
    obs = np.zeros(task.obs_dim, dtype=np.float32)
    seconds = time_actions(planner, obs, warmup=2, repeats=repeats)
    c = planner_cfg
    particles = 1 if c.propagation == "expectation" else c.num_particles
    members = preset.ensemble.num_members if c.propagation == "expectation" else 1
    passes = c.cem.population * particles * members * c.horizon * c.cem.iterations
    flops = passes * mlp_flops([task.model_in_dim, *preset.ensemble.hidden, 2 * task.model_out_dim])
    dtype = getattr(torch, preset.ensemble.inference_dtype)
    peak = matmul_gflops(dtype)
    peak32 = peak if dtype == torch.float32 else matmul_gflops(torch.float32)
    achieved = flops / seconds / 1e9
    return {"ms_per_action": 1000 * seconds, "gflop_per_action": flops / 1e9,
            "achieved_gflops": achieved, "peak_gflops": peak, "fraction_of_peak": achieved / peak,
            "peak_fp32_gflops": peak32, "fraction_of_fp32_peak": achieved / peak32}


def main() -> None:
    p = CleanParser(prog="python -m runs.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="cartpole", choices=("cartpole", "inverted_pendulum"))
    p.add_argument("--presets", default="fast,paper",
                   help="comma-separated presets to time (default: %(default)s)")
    p.add_argument("--repeats", type=int, default=5, help="timed actions per preset")
    args = p.parse_args()
    presets = args.presets.split(",")
    for name in presets:
        if name not in PRESET_NAMES:
            p.error(f"preset '{name}' is not one of {', '.join(PRESET_NAMES)}")
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    for name in presets:
        preset = get_preset(args.task, name)
        c = preset.planner
        r = bench_ensemble(args.task, name, args.repeats)
        print(f"{args.task} {name} ensemble hidden={preset.ensemble.hidden} "
              f"{preset.ensemble.inference_dtype} pop={c.cem.population} P={c.num_particles} "
              f"H={c.horizon} iters={c.cem.iterations} {c.propagation}: "
              f"{r['ms_per_action']:.1f} ms/action, {r['gflop_per_action']:.1f} GFLOP/action, "
              f"{r['achieved_gflops']:.0f} GFLOP/s = {100 * r['fraction_of_peak']:.0f}% of "
              f"{r['peak_gflops']:.0f} GFLOP/s {preset.ensemble.inference_dtype} matmul peak "
              f"({100 * r['fraction_of_fp32_peak']:.0f}% of fp32 peak {r['peak_fp32_gflops']:.0f})")


if __name__ == "__main__":
    main()
