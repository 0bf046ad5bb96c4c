"""Cartpole swing-up returns of the epinet at the fast preset, planning with float32 and with
bfloat16 base matmuls, seeds 0-2, 5 MPC trials each (the CI learning test's setting).
``python docs/bench/epinet_dtype_returns.py [TRIALS]``; one line per run."""
import sys
from dataclasses import replace

import torch

from pets_torch.loop import Streams, run_pets
from pets_torch.tasks import make_task
from runs.launch.presets import get_preset, make_model

trials = int(sys.argv[1]) if len(sys.argv) > 1 else 5
torch.set_num_threads(1)
task = make_task("cartpole")
for seed in (0, 1, 2):
    for dtype in ("float32", "bfloat16"):
        preset = get_preset("cartpole", "fast")
        preset = replace(preset, epinet=replace(preset.epinet, planning_dtype=dtype))
        streams = Streams.from_seed(seed)
        model = make_model("epinet", task, preset, streams, "cpu")
        results = run_pets(task, model, preset.planner, trials, streams)
        rets = [round(r.ret, 1) for r in results[1:]]
        ms = [round(r.plan_ms_per_step, 1) for r in results[1:] if r.plan_ms_per_step]
        print(f"seed {seed} {dtype:8s} returns {rets} best {max(rets)} plan ms/step {ms}", flush=True)
