"""The runs' own last models scored on every run's last trial.

``python docs/bench/heldout_models.py RUN_DIR [RUN_DIR ...]`` (runs of one task): each run's
checkpoint model (the one that planned its last trial, fit on the trials before it) predicts
the last trial's transitions of every run given. Those transitions are held out from all of
the models. Per (model, data) cell it prints the error of the mean prediction (mean over the
model's members or 8 epinet indices, squared error averaged over the transitions and target
dimensions), the predicted variance (aleatoric plus the variance of the members' means,
averaged the same way) and the predictive NLL of :func:`pets_torch.uncertainty.measure`.
An error far above the predicted variance is an over-confident model.
"""
from __future__ import annotations

import sys
from pathlib import Path

import torch

from pets_torch.buffer import ReplayBuffer, model_data
from pets_torch.uncertainty import measure
from runs.inspect.run_model import load_run_model
from runs.rundir import CHECKPOINT, load_checkpoint, read_trials

INDICES = 8


def last_trial(run_dir: Path, task) -> tuple[torch.Tensor, torch.Tensor]:
    """``(inputs, targets)`` of the run's last trial."""
    rows = read_trials(run_dir / "trials.csv")
    start = int(rows[-2]["env_steps"])
    buffer = ReplayBuffer.from_state(load_checkpoint(run_dir / CHECKPOINT)["buffer"])
    return model_data(task, *buffer.tensors(start))


def main(run_dirs: list[Path]) -> None:
    torch.set_num_threads(1)
    loaded = [load_run_model(d) for d in run_dirs]
    task = loaded[0][0].task
    data = [last_trial(d, task) for d in run_dirs]
    names = [d.name for d in run_dirs]
    print("error of the mean / predicted variance / NLL, on the last trial of:\n")
    print("| model | " + " | ".join(names) + " |")
    print("| --- |" + " --- |" * len(names))
    for name, (_, model) in zip(names, loaded):
        cells = []
        for inputs, targets in data:
            mean, logvar = model.predict_all(inputs, INDICES, torch.Generator().manual_seed(0))
            error = float(((mean.mean(0) - targets) ** 2).mean())
            variance = float((logvar.exp().mean(0) + mean.var(0, unbiased=False)).mean())
            nll = measure(model, inputs, targets, INDICES, torch.Generator().manual_seed(0)).nll
            cells.append(f"{error:.4f} / {variance:.4f} / {nll:.1f}")
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: python docs/bench/heldout_models.py RUN_DIR [RUN_DIR ...]")
    main([Path(a) for a in sys.argv[1:]])
