"""Seconds of one model fit at the data sizes of trials 10, 50 and 100 (150-step episodes),
with the fast preset's step cap and, at trial 100, without it."""
from dataclasses import replace

import torch

from runs.inspect.bench import bench_training
from runs.launch.presets import get_preset

torch.set_num_threads(1)
for task in ("pusher", "reacher3d"):
    preset = get_preset(task, "fast")
    for trial in (10, 50, 100):
        rows = 150 * (trial + 1)
        s = bench_training("ensemble", task, preset, rows)
        print(f"[train {task} trial {trial}] {rows} rows, cap {preset.ensemble.max_train_steps}: {s:.1f} s", flush=True)
    nocap = replace(preset, ensemble=replace(preset.ensemble, max_train_steps=None))
    s = bench_training("ensemble", task, nocap, 150 * 101)
    print(f"[train {task} trial 100] {150 * 101} rows, no cap: {s:.1f} s", flush=True)
