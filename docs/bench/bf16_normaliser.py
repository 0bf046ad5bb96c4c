"""bfloat16 planning accuracy with the input normaliser folded into the first layer or applied
first, on a task's own inputs.

Fits the fast preset's ensemble once on ``EPISODES`` episodes of random actions, then predicts
the next ``HELD`` episodes' transitions in float32 (the reference) and in bfloat16 two ways:
the normaliser folded into the first layer before the cast (``W / std``, ``b - (mean / std) W``,
as planning did before), and the inputs standardised in float32 first (as planning does now).
Prints the mean absolute difference to float32 in units of each target's std (targets that
varied), and the largest
``|mean| / std`` of the inputs.

``python docs/bench/bf16_normaliser.py TASK [EPISODES [HELD]]``, or
``python docs/bench/bf16_normaliser.py TASK RUN_DIR``: a run's own transitions instead (the
first two thirds fit, the rest held out), where the planner moves what random actions do not.
"""
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from pets_torch.buffer import ReplayBuffer, model_data
from pets_torch.ensemble import ProbabilisticEnsemble
from pets_torch.loop import run_episode
from pets_torch.tasks import make_task
from runs.launch.presets import get_preset
from runs.rundir import load_checkpoint

torch.set_num_threads(1)

task_name = sys.argv[1]
run_dir = Path(sys.argv[2]) if len(sys.argv) > 2 and not sys.argv[2].isdigit() else None
episodes = int(sys.argv[2]) if len(sys.argv) > 2 and run_dir is None else 10
held = int(sys.argv[3]) if len(sys.argv) > 3 else 2
task = make_task(task_name)
config = replace(get_preset(task_name, "fast").ensemble, planning_dtype="float32")
env = task.make_env()
env.reset(seed=0)
rng = np.random.default_rng(0)
low, high = task.action_bounds()
buffer = ReplayBuffer(task.obs_dim, task.act_dim)
if run_dir is None:
    for _ in range(episodes + held):
        run_episode(env, lambda _o: rng.uniform(low, high).astype(np.float32), buffer,
                    task.episode_length)
else:
    buffer = ReplayBuffer.from_state(load_checkpoint(run_dir / "checkpoint.pt")["buffer"])
x, y = model_data(task, *buffer.tensors())
split = episodes * task.episode_length if run_dir is None else 2 * x.shape[0] // 3
model = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim, config,
                              torch.Generator().manual_seed(0))
model.fit(x[:split], y[:split], torch.Generator().manual_seed(1))
hx, hy = x[split:], y[split:]
rows = hx.unsqueeze(0).expand(model.num_members, -1, -1)
with torch.no_grad():
    ref, _ = model._infer(rows)
    norm = model.normalizer
    w0 = model.weights[0] / norm.std[:, None]
    b0 = model.biases[0] - ((norm.mean / norm.std) @ model.weights[0]).unsqueeze(1)
    bf = torch.bfloat16
    ws = [w.detach().to(bf) for w in [w0, *model.weights[1:]]]
    bs = [b.detach().to(bf) for b in [b0, *model.biases[1:]]]
    folded, _ = model._head(model._mlp(rows.to(bf), ws, bs).float())
    model16 = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim,
                                    replace(config, planning_dtype="bfloat16"))
    model16.set_state(model.get_state())
    first, _ = model16._infer(rows)
scale = hy.std(0)
moving = scale > 1e-8  # targets that never changed (an untouched object) have no scale
ratio = (norm.mean.abs() / norm.std).max()
print(f"{task_name}: largest input |mean| / std {float(ratio):.1f}")
for label, pred in (("bfloat16, normaliser folded into the first layer", folded),
                    ("bfloat16, inputs standardised in float32 first", first)):
    error = ((pred - ref).abs()[..., moving] / scale[moving]).mean()
    print(f"{label}: {float(error):.4f} target std ({int(moving.sum())} of {len(scale)} targets)")
