"""What a model's held-out NLL is made of: each index alone, the mixture, and the mixture with
its indices' means spread c times as far from their mean (c = 0 is the centred NLL).

The run's checkpoint model (no fits replayed) is scored on trials A .. A + K - 1 of another run
of the same task, which it never saw. Nats per transition, the marginal NLL of the mixture over
the K indices (an ensemble's members, or 32 index samples of an epinet) and the joint NLL over
10 consecutive steps.

``python docs/bench/nll_parts.py RUN_DIR DATA_RUN_DIR A K``, e.g.
``python docs/bench/nll_parts.py docs/runs_in_progress/pusher-epinet-tsinf-fast-s1
docs/runs_in_progress/pusher-ensemble-tsinf-fast-s1 91 10``. One torch thread.
"""
import os

os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false"
import sys
from pathlib import Path

import torch

from pets_torch.buffer import model_data
from pets_torch.quality import consecutive_sets, joint_nll, log_likelihoods
from pets_torch.uncertainty import predictive_nll
from runs.inspect.quality import heldout_transitions
from runs.inspect.run_model import load_run_model

torch.set_num_threads(1)
run_dir, data_dir = Path(sys.argv[1]), Path(sys.argv[2])
first, count = int(sys.argv[3]), int(sys.argv[4])
settings, model = load_run_model(run_dir)
obs, act, nxt, lengths, label = heldout_transitions(data_dir, first, count, "cpu")
x, y = model_data(settings.task, obs, act, nxt)
mean, logvar = model.predict_all(x, 32, torch.Generator().manual_seed(0))
mean, logvar, y = mean.double(), logvar.double(), y.double()
print(f"{run_dir.name} ({settings.model}) on {label}, {x.shape[0]} transitions, "
      f"{mean.shape[0]} indices")
alone = -log_likelihoods(mean, logvar, y).mean(1)
print(f"each index alone: {alone.min():.2f} to {alone.max():.2f} (mean {alone.mean():.2f})")
centre, sets = mean.mean(0), consecutive_sets(lengths, 10)
for c in (0.0, 1.0, 2.0, 3.0):
    spread = centre + c * (mean - centre)
    print(f"means spread x{c:g}: NLL {float(predictive_nll(spread, logvar, y).mean()):.2f}, "
          f"joint consecutive {float(joint_nll(spread, logvar, y, sets).mean()):.2f}")
