"""Where one fast-preset ensemble action goes: torch.profiler's op table over 3 actions after
a warm-up, one torch thread. ``python docs/bench/profile_plan.py [TASK]`` (default pusher)."""
import sys

import numpy as np
import torch
from torch.profiler import ProfilerActivity, profile

from pets_torch.loop import Streams
from pets_torch.mpc import MPCPlanner
from pets_torch.tasks import make_task
from runs.inspect.bench import Overrides, apply_overrides
from runs.launch.presets import get_preset, make_model

task_name = sys.argv[1] if len(sys.argv) > 1 else "pusher"
torch.set_num_threads(1)
preset = apply_overrides(get_preset(task_name, "fast"), Overrides())
task = make_task(task_name)
model = make_model("ensemble", task, preset, Streams.from_seed(0), "cpu")
g = torch.Generator().manual_seed(0)
x = torch.randn(256, task.model_in_dim, generator=g)
model.fit(x, 0.1 * torch.randn(256, task.model_out_dim, generator=g), g)
planner = MPCPlanner(task, model, preset.planner, Streams.from_seed(0).plan)
obs = np.zeros(task.obs_dim, dtype=np.float32)
for _ in range(1):
    planner.act(obs)
with profile(activities=[ProfilerActivity.CPU], with_stack=False, record_shapes=False) as prof:
    for _ in range(3):
        planner.act(obs)
print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=30))
