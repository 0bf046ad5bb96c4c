"""The epinet's settings on a task, chosen by model-quality scores rather than the mean's error.

Collects ``EPISODES`` episodes of uniformly random actions (seeded), fits each model as a run
does (repeated fits that carry their parameters over, on 1/3, 2/3 and all of them, the fast
preset's step cap), and scores the last fit with :func:`pets_torch.quality.score` on two held-out
sets: ``HELD`` more random episodes (inside the data), and the MPC trials of ``RUN_DIR`` (where a
planner goes: off the random data). Prints one markdown row per model: MSE, marginal and joint
NLL (nats per transition, tau = 10), the epistemic variance of the mean and its ratio to the
ensemble's, the calibration's rank correlation, and the log-variance bounds' smallest gap and
share of predictions at a bound.

``python docs/bench/epinet_settings.py TASK RUN_DIR [EPISODES [HELD]]``, e.g.
``python docs/bench/epinet_settings.py pusher results/pusher-ensemble-tsinf-fast-s7`` (``-`` for
RUN_DIR: the random held-out episodes only).
One torch thread, XLA on one thread.
"""
import os

os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false"
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from pets_torch.buffer import ReplayBuffer, model_data
from pets_torch.loop import Streams, run_episode
from pets_torch.quality import score
from pets_torch.tasks import make_task
from pets_torch.uncertainty import measure
from runs.inspect.quality import heldout_transitions
from runs.launch.presets import get_preset, make_model, on_device
from runs.rundir import read_trials

torch.set_num_threads(1)
task_name, run_dir = sys.argv[1], Path(sys.argv[2])
episodes = int(sys.argv[3]) if len(sys.argv) > 3 else 15
held = int(sys.argv[4]) if len(sys.argv) > 4 else 5
task = make_task(task_name)
preset = on_device(get_preset(task_name, "fast"), "cpu")

env = task.make_env()
env.reset(seed=12345)
rng = np.random.default_rng(12345)
low, high = task.action_bounds()
buffer = ReplayBuffer(task.obs_dim, task.act_dim)
for _ in range(episodes + held):
    run_episode(env, lambda _o: rng.uniform(low, high).astype(np.float32), buffer,
                task.episode_length)
obs, act, nxt = buffer.tensors()
per = task.episode_length
train_rows = episodes * per
x, y = model_data(task, obs[:train_rows], act[:train_rows], nxt[:train_rows])
hx, hy = model_data(task, obs[train_rows:], act[train_rows:], nxt[train_rows:])
sets = [("random", hx, hy, [per] * held)]
if str(run_dir) != "-":  # "-": no run, the random held-out episodes only
    num_trials = len(read_trials(run_dir / "trials.csv"))
    mobs, mact, mnxt, mlengths, mlabel = heldout_transitions(run_dir, 1, num_trials - 1, "cpu")
    mx, my = model_data(task, mobs, mact, mnxt)
    sets.append(("MPC", mx, my, mlengths))
    print(f"{task_name}: {episodes} random episodes for the fits; held out: {held} random "
          f"episodes and {mlabel} ({mx.shape[0]} MPC transitions)")
else:
    print(f"{task_name}: {episodes} random episodes for the fits; held out: {held} random "
          "episodes")

variants = [("ensemble", "ensemble", preset)]
for scale in (0.1, 0.3, 1.0, 3.0):
    variants.append((f"epinet prior {scale:g}", "epinet",
                     replace(preset, epinet=replace(preset.epinet, prior_scale=scale))))
for label, changes in (("epinet prior 1, index 16", {"prior_scale": 1.0, "index_dim": 16}),
                       ("epinet prior 1, heads 50,50", {"prior_scale": 1.0,
                                                        "epinet_hidden": (50, 50)})):
    variants.append((label, "epinet", replace(preset, epinet=replace(preset.epinet, **changes))))
only = os.environ.get("ONLY")
if only:
    variants = [v for v in variants if v[0] in only.split(";")]

print("| model | set | MSE | NLL | joint random | joint dyadic | joint consecutive | "
      "epistemic var | / ensemble | rank corr | min gap | at bound | fit s |")
print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
ensemble_var: dict[str, float] = {}
for label, name, p in variants:
    streams = Streams.from_seed(0)
    model = make_model(name, task, p, streams, "cpu")
    t0 = time.perf_counter()
    for k in (episodes // 3, 2 * episodes // 3, episodes):
        model.fit(x[:k * per], y[:k * per], streams.train)
    fit_s = time.perf_counter() - t0
    for set_name, sx, sy, lengths in sets:
        gen = torch.Generator().manual_seed(0)
        s = score(model, sx, sy, gen, num_indices=32, episode_lengths=lengths)
        m = measure(model, sx, sy, 8, gen)
        if name == "ensemble":
            ensemble_var[set_name] = s.epistemic_var
        ratio = s.epistemic_var / ensemble_var[set_name] if set_name in ensemble_var else float("nan")
        print(f"| {label} | {set_name} | {s.mse:.4g} | {s.marginal_nll:.2f} | "
              f"{s.joint_random:.2f} | {s.joint_dyadic:.2f} | {s.joint_consecutive:.2f} | "
              f"{s.epistemic_var:.3g} | {ratio:.3g} | {s.calibration.rank_correlation:.2f} | "
              f"{m.bound_gap:.2f} | {m.at_bound:.2f} | {fit_s:.0f} |", flush=True)
