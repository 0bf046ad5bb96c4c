"""Planner A/B in one process: the ensemble's reused hidden-layer outputs on and off,
interleaved actions, min over rounds. python docs/bench/scratch_ab.py THREADS ROUNDS"""
import sys
import time

import numpy as np
import torch

from pets_torch.ensemble import ProbabilisticEnsemble
from pets_torch.loop import Streams
from pets_torch.mpc import MPCPlanner
from pets_torch.tasks import make_task
from runs.inspect.bench import Overrides, apply_overrides
from runs.launch.presets import get_preset, make_model

threads, rounds = int(sys.argv[1]), int(sys.argv[2])
torch.set_num_threads(threads)
real = ProbabilisticEnsemble._scratch_for
CONFIGS = [
    ("pusher fast", "pusher", Overrides()),
    ("reacher3d fast", "reacher3d", Overrides()),
    ("large fp32 tsinf", "cartpole", Overrides(7, (200,) * 4, 350, 21, 15, 5, "tsinf", "float32")),
    ("large fp32 ts1", "cartpole", Overrides(7, (200,) * 4, 350, 21, 15, 5, "ts1", "float32")),
    ("large bf16 tsinf", "cartpole", Overrides(7, (200,) * 4, 350, 21, 15, 5, "tsinf", "bfloat16")),
]
for label, task_name, o in CONFIGS:
    preset = apply_overrides(get_preset(task_name, "fast"), o)
    task = make_task(task_name)
    model = make_model("ensemble", task, preset, Streams.from_seed(0), "cpu")
    g = torch.Generator().manual_seed(0)
    x = torch.randn(256, task.model_in_dim, generator=g)
    model.fit(x, 0.1 * torch.randn(256, task.model_out_dim, generator=g), g)
    obs = np.zeros(task.obs_dim, dtype=np.float32)
    best = {"reused": 1e9, "fresh": 1e9}
    acts = {}
    for r in range(rounds):
        for mode in best:
            ProbabilisticEnsemble._scratch_for = real if mode == "reused" else (lambda self, b, n: None)
            planner = MPCPlanner(task, model, preset.planner, Streams.from_seed(0).plan)
            planner.act(obs) if r == 0 else None  # warm-up in round 0
            planner = MPCPlanner(task, model, preset.planner, Streams.from_seed(0).plan)
            s = time.perf_counter()
            a = planner.act(obs)
            best[mode] = min(best[mode], time.perf_counter() - s)
            acts[mode] = a
    ProbabilisticEnsemble._scratch_for = real
    same = np.array_equal(acts["reused"], acts["fresh"])
    print(f"{label:18s} fresh {1e3 * best['fresh']:8.1f} ms  reused {1e3 * best['reused']:8.1f} ms  "
          f"fresh/reused {best['fresh'] / best['reused']:.2f}x  same action: {same}", flush=True)
