"""``python -m runs.bench``: milliseconds per MPC action for each model, the share of the machine's
matmul throughput the planner achieves, and the share of planning time spent outside the network
passes (gathers, sampling, rewards, bridge crossings, dispatch), all measured in this one run.

FLOPs per action = (network passes) x 2 * sum(in * out over layers), with passes =
population x particles x horizon x CEM iterations (x B under ``expectation`` for the ensemble;
the epinet adds its epinet and prior MLPs). The peak is the GFLOP/s of a large square matmul
in the same dtype, timed in the same run.
"""
from __future__ import annotations

import contextlib
import statistics
import time
from dataclasses import replace
from typing import Callable, Iterator

import numpy as np
import torch
from torch import Tensor

from pets_torch.loop import Streams
from pets_torch.mpc import MPCPlanner
from pets_torch.tasks import make_task
from runs.cli import MODELS, CleanParser, default_threads, make_model
from runs.presets import PRESET_NAMES, PRESETS, Preset, get_preset


def matmul_gflops(dtype: torch.dtype, n: int = 2048, repeats: int = 10) -> float:
    """Throughput of an ``n x n`` torch matmul in ``dtype`` on this machine, GFLOP/s."""
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    for _ in range(2):
        a @ b
    t0 = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2 * n**3 * repeats / (time.perf_counter() - t0) / 1e9


@contextlib.contextmanager
def launcher_threads(model_name: str) -> Iterator[None]:
    """torch threads as the launcher sets them (:func:`runs.cli.default_threads`)."""
    threads = torch.get_num_threads()
    if default_threads(model_name) is not None:
        torch.set_num_threads(default_threads(model_name))
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0))


def mlp_flops(sizes: list[int]) -> int:
    """FLOPs of one pass of an MLP with layer sizes ``[in, h1, ..., out]``."""
    return 2 * sum(i * o for i, o in zip(sizes[:-1], sizes[1:]))


def median_seconds(fn: Callable[[], object], warmup: int, repeats: int) -> float:
    """Median wall seconds of ``fn()``."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _flops_per_pass(model_name: str, preset: Preset, in_dim: int, out_dim: int) -> int:
    if model_name == "ensemble":
        return mlp_flops([in_dim, *preset.ensemble.hidden, 2 * out_dim])
    cfg = preset.epinet
    base = mlp_flops([in_dim, *cfg.hidden, 2 * out_dim])
    head_in = in_dim + cfg.hidden[-1] + cfg.index_dim
    head = mlp_flops([head_in, *cfg.epinet_hidden, out_dim * cfg.index_dim])
    return base + 2 * head  # learnable epinet and prior


def network_seconds(model_name: str, model, n: int, in_dim: int) -> float:
    """Median seconds of one bare network evaluation on ``n`` particles (no planner around it)."""
    x = torch.randn(n, in_dim)
    index = model.sample_index(1, n, torch.Generator().manual_seed(0))
    if model_name == "ensemble":
        grouped = x.view(model.num_members, n // model.num_members, in_dim)
        return median_seconds(lambda: model._infer(grouped), 5, 30)
    import epinet_jax
    from bridge import torch_to_jax

    net, (params, state) = model.network, model.params
    xj, zj = torch_to_jax(x), torch_to_jax(index)
    return median_seconds(
        lambda: epinet_jax.predict(net, params, state, xj, zj)[0].block_until_ready(), 5, 30)


def bench(model_name: str, task_name: str, preset_name: str, repeats: int, warmup: int = 2,
          bonus: float = 0.0, ensemble_dtype: str | None = None) -> dict[str, float]:
    """Time one CEM plan of ``model_name`` under a preset (with epistemic bonus ``bonus``;
    ``ensemble_dtype`` overrides the preset's ensemble inference dtype)."""
    task = make_task(task_name)
    preset = _with_ensemble_dtype(get_preset(task_name, preset_name), ensemble_dtype)
    # replan_every=1: every timed act() is a CEM plan (the per-env-step cost is this / K).
    cfg = replace(preset.planner, cem=replace(preset.planner.cem, min_variance=0.0),
                  epistemic_bonus=bonus, replan_every=1)
    streams = Streams.from_seed(0)
    model = make_model(model_name, task, preset, streams, "cpu")
    g = torch.Generator().manual_seed(0)
    x = torch.randn(256, task.model_in_dim, generator=g)
    model.fit(x, 0.1 * torch.randn(256, task.model_out_dim, generator=g), g)  # real weights
    planner = MPCPlanner(task, model, cfg, streams.plan)
    obs = np.zeros(task.obs_dim, dtype=np.float32)
    seconds = median_seconds(lambda: planner.act(obs), warmup, repeats)
    particles = 1 if cfg.propagation == "expectation" else cfg.num_particles
    n = cfg.cem.population * particles
    calls = cfg.horizon * cfg.cem.iterations
    net_s = calls * network_seconds(model_name, model, n, task.model_in_dim)
    flops = calls * n * _flops_per_pass(model_name, preset, task.model_in_dim, task.model_out_dim)
    dtype_name = preset.ensemble.inference_dtype if model_name == "ensemble" else "float32"
    threads = torch.get_num_threads()
    torch.set_num_threads(_cores())
    peak = matmul_gflops(getattr(torch, dtype_name))  # the machine's peak, all cores
    torch.set_num_threads(threads)
    achieved = flops / seconds / 1e9
    return {"ms_per_action": 1000 * seconds, "network_ms_per_action": 1000 * net_s,
            "outside_network_share": max(0.0, 1 - net_s / seconds),
            "gflop_per_action": flops / 1e9, "achieved_gflops": achieved, "dtype": dtype_name,
            "peak_gflops": peak, "fraction_of_peak": achieved / peak}


def _with_ensemble_dtype(preset: Preset, dtype: str | None) -> Preset:
    if dtype is None:
        return preset
    return replace(preset, ensemble=replace(preset.ensemble, inference_dtype=dtype))


def mlp_kernels_ms(sizes: list[int], rows: int, repeats: int = 200) -> dict[str, float]:
    """One swish MLP pass ``[rows, sizes[0]] -> [rows, sizes[-1]]`` with the same weights in torch
    (float32 and bfloat16, this process's torch threads) and in XLA (float32): the frameworks'
    kernels alone, with no model code, bridge or planner around them. Milliseconds per pass."""
    import jax
    import jax.numpy as jnp

    g = torch.Generator().manual_seed(0)
    weights = [0.1 * torch.randn(i, o, generator=g) for i, o in zip(sizes[:-1], sizes[1:])]
    biases = [torch.zeros(o) for o in sizes[1:]]
    x = torch.randn(rows, sizes[0], generator=g)

    def torch_pass(dtype: torch.dtype) -> Callable[[], Tensor]:
        ws, bs, h0 = [w.to(dtype) for w in weights], [b.to(dtype) for b in biases], x.to(dtype)

        @torch.inference_mode()
        def run() -> Tensor:
            h = h0
            for i, (w, b) in enumerate(zip(ws, bs)):
                h = torch.addmm(b, h, w)
                h = torch.nn.functional.silu(h) if i < len(ws) - 1 else h
            return h
        return run

    @jax.jit
    def xla_pass(ws, bs, h):
        for i, (w, b) in enumerate(zip(ws, bs)):
            h = h @ w + b
            h = jax.nn.swish(h) if i < len(ws) - 1 else h
        return h

    jw, jb = [jnp.asarray(w.numpy()) for w in weights], [jnp.asarray(b.numpy()) for b in biases]
    jx = jnp.asarray(x.numpy())
    return {
        "torch float32": 1000 * median_seconds(torch_pass(torch.float32), 10, repeats),
        "torch bfloat16": 1000 * median_seconds(torch_pass(torch.bfloat16), 10, repeats),
        "XLA float32": 1000 * median_seconds(
            lambda: xla_pass(jw, jb, jx).block_until_ready(), 10, repeats),
    }


def bench_training(model_name: str, task_name: str, preset_name: str, rows: int) -> float:
    """Seconds of one ``fit`` call (the preset's epochs) on ``rows`` transitions."""
    task = make_task(task_name)
    preset = get_preset(task_name, preset_name)
    model = make_model(model_name, task, preset, Streams.from_seed(0), "cpu")
    g = torch.Generator().manual_seed(0)
    x = torch.randn(rows, task.model_in_dim, generator=g)
    y = 0.1 * torch.randn(rows, task.model_out_dim, generator=g)
    model.fit(x[:64], y[:64], g)  # compile / warm up
    return model.fit(x, y, g).seconds


def main() -> None:
    p = CleanParser(prog="python -m runs.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="cartpole", choices=tuple(PRESETS))
    p.add_argument("--presets", default="fast,paper", help="comma-separated (default: %(default)s)")
    p.add_argument("--models", default="ensemble,epinet", help="comma-separated (default: %(default)s)")
    p.add_argument("--repeats", type=int, default=5, help="timed actions per setting")
    p.add_argument("--warmup", type=int, default=2, help="untimed actions first (compilation)")
    p.add_argument("--bonus", type=float, default=0.0,
                   help="also time planning with this epistemic bonus beta and print the cost ratio")
    p.add_argument("--ensemble-dtype", choices=("float32", "bfloat16"), default=None,
                   help="ensemble inference dtype instead of the preset's (the epinet is float32; "
                        "float32 here compares the two at equal precision)")
    p.add_argument("--train-rows", type=int, default=2000,
                   help="transitions for the training-time figure (default: %(default)s)")
    p.add_argument("--kernels", action="store_true",
                   help="also time one bare swish MLP pass of the base network's shape at the "
                        "planner's row count in torch and XLA (the frameworks' kernels alone)")
    args = p.parse_args()
    presets, models = args.presets.split(","), args.models.split(",")
    for name in presets:
        if name not in PRESET_NAMES:
            p.error(f"preset '{name}' is not one of {', '.join(PRESET_NAMES)}")
    for name in models:
        if name not in MODELS:
            p.error(f"model '{name}' is not one of {', '.join(MODELS)}")
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; task {args.task}")
    for preset_name in presets:
        c = get_preset(args.task, preset_name).planner
        print(f"\n[{preset_name}] pop={c.cem.population} P={c.num_particles} H={c.horizon} "
              f"iters={c.cem.iterations} {c.propagation}"
              + (f" (timed per plan; the preset plans every {c.replan_every} steps)"
                 if c.replan_every > 1 else ""))
        results = {}
        for model_name in models:
            with launcher_threads(model_name):
                r = results[model_name] = bench(model_name, args.task, preset_name, args.repeats,
                                                args.warmup, ensemble_dtype=args.ensemble_dtype)
            print(f"  {model_name:8s} {r['ms_per_action']:8.1f} ms/action  "
                  f"{r['gflop_per_action']:7.1f} GFLOP/action  {r['achieved_gflops']:5.0f} GFLOP/s = "
                  f"{100 * r['fraction_of_peak']:3.0f}% of {r['peak_gflops']:.0f} GFLOP/s "
                  f"{r['dtype']} matmul  outside network: {100 * r['outside_network_share']:.0f}%")
        if len(results) == 2:
            ratio = results["epinet"]["ms_per_action"] / results["ensemble"]["ms_per_action"]
            print(f"  epinet / ensemble planning time: {ratio:.2f}x")
        if args.bonus:
            for model_name in models:
                with launcher_threads(model_name):
                    r = bench(model_name, args.task, preset_name, args.repeats, args.warmup,
                              args.bonus, args.ensemble_dtype)
                base = results[model_name]["ms_per_action"]
                print(f"  {model_name:8s} with bonus {args.bonus:g}: {r['ms_per_action']:.1f} ms/action "
                      f"= {r['ms_per_action'] / base:.2f}x without")
        if args.kernels:
            task, ens = make_task(args.task), get_preset(args.task, preset_name).ensemble
            rows = c.cem.population * (1 if c.propagation == "expectation" else c.num_particles)
            sizes = [task.model_in_dim, *ens.hidden, 2 * task.model_out_dim]
            k = mlp_kernels_ms(sizes, rows)
            print(f"  bare MLP {'x'.join(map(str, sizes))} on {rows} rows, torch "
                  f"{torch.get_num_threads()} threads: "
                  + ", ".join(f"{name} {ms:.2f} ms" for name, ms in k.items())
                  + f"; XLA / torch float32 {k['XLA float32'] / k['torch float32']:.2f}x")
        for model_name in models:
            s = bench_training(model_name, args.task, preset_name, args.train_rows)
            print(f"  {model_name:8s} training: {s:.2f} s per fit on {args.train_rows} transitions")


if __name__ == "__main__":
    main()
