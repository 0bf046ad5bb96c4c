"""How the epinet's prior scale changes what one fit learns, on a recorded run's own data.

Fits the ensemble and the epinet at several prior scales on the first ``TRAIN`` transitions of
a run's replay buffer (trial 0 on), as a run's trial would (fast preset, its step cap), and
scores each on the next ``HELD`` transitions, which no fit saw: held-out predictive NLL
(nats), mean aleatoric variance, mean epistemic JSD and the MSE of the index-mean prediction.

``python docs/bench/prior_fit.py RUN_DIR TRAIN HELD [SCALES [STEPS]]``, e.g.
``python docs/bench/prior_fit.py results/repro/halfcheetah-ensemble-tsinf-fast-s0 6000 2000
1,0.3,0.1``. ``STEPS`` (e.g. ``2500,10000``) fits both models at each cap on gradient steps
instead of the preset's. One torch thread, XLA on one thread.
"""
import os

# Before jax is imported: XLA on one thread, as a run beside another run plans.
os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false"
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import torch

from pets_torch.buffer import ReplayBuffer, model_data
from pets_torch.loop import Streams
from pets_torch.tasks import make_task
from pets_torch.uncertainty import measure
from runs.launch.presets import get_preset, make_model
from runs.rundir import CHECKPOINT, CONFIG, load_checkpoint

torch.set_num_threads(1)
run_dir, train, held = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
scales = [float(s) for s in (sys.argv[4] if len(sys.argv) > 4 else "1,0.3,0.1").split(",")]
caps = [int(c) for c in sys.argv[5].split(",")] if len(sys.argv) > 5 else [None]
task_name = json.loads((run_dir / CONFIG).read_text())["task"]
task = make_task(task_name)
preset = get_preset(task_name, "fast")
buffer = ReplayBuffer.from_state(load_checkpoint(run_dir / CHECKPOINT)["buffer"])
obs, act, nxt = buffer.tensors()
x, y = model_data(task, obs[:train], act[:train], nxt[:train])
hx, hy = model_data(task, obs[train:train + held], act[train:train + held], nxt[train:train + held])
print(f"{task_name}: fit on transitions 0-{train}, scored on {train}-{train + held}")
print("model | fit s | held-out NLL | aleatoric var | epistemic JSD | mean MSE")
rows = []
for cap in caps:
    p = preset if cap is None else preset.map_models(lambda c: replace(c, max_train_steps=cap))
    steps = "" if cap is None else f", {cap} steps"
    rows += [(f"ensemble{steps}", p)] + [
        (f"epinet prior {s:g}{steps}", replace(p, epinet=replace(p.epinet, prior_scale=s)))
        for s in scales]
for label, p in rows:
    streams = Streams.from_seed(0)
    model = make_model(label.split()[0].rstrip(","), task, p, streams, "cpu")
    t0 = time.perf_counter()
    model.fit(x, y, streams.train)
    fit_s = time.perf_counter() - t0
    alea, epi, nll, _, _ = measure(model, hx, hy, 8, streams.measure)
    mean, _ = model.predict_all(hx, 8, streams.measure)
    mse = float(((mean.mean(0) - hy) ** 2).mean())
    print(f"{label} | {fit_s:.1f} | {nll:.2f} | {alea:.3f} | {epi:.3f} | {mse:.4f}", flush=True)
