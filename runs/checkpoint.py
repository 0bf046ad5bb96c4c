"""A finished or cut-off run directory's trained model, loaded for replanning (``runs.video``,
``runs.evaluate``)."""
from __future__ import annotations

import json
from pathlib import Path

import torch

from pets_torch.buffer import ReplayBuffer, model_data
from pets_torch.dynamics import DynamicsModel
from pets_torch.loop import Streams
from runs.launchers import launcher_for
from runs.models import make_model
from runs.results import read_trials
from runs.settings import ARGV, CHECKPOINT, CONFIG, RunSettings, resolve


def _trial_start(run_dir: Path, trial: int) -> int:
    """Transitions collected before trial ``trial`` (``env_steps`` of the trial before it)."""
    for row in read_trials(run_dir / "trials.csv"):
        if int(row["trial"]) == trial - 1:
            return int(row["env_steps"])
    raise ValueError(f"trials.csv of {run_dir} has no trial {trial - 1}")


def load_run_model(run_dir: Path, trial: int | None = None,
                   device: str | None = None) -> tuple[RunSettings, DynamicsModel]:
    """``(settings, model)`` of a run directory: its command line resolved as ``--resume``
    would, and the model as :func:`replay` uses it, on ``device`` (default: the run's)."""
    config = json.loads((run_dir / CONFIG).read_text())
    settings = resolve(launcher_for(config["task"]), json.loads((run_dir / ARGV).read_text()))
    device = device or settings.device
    task = settings.task
    streams = Streams.from_seed(settings.seed, device)  # the run's own model initialisation
    model = make_model(settings.model, task, settings.preset, streams, device)
    checkpoint = torch.load(run_dir / CHECKPOINT, map_location=device, weights_only=False)
    if trial is None:
        model.set_state(checkpoint["model"])
    else:
        n = _trial_start(run_dir, trial)
        obs, act, next_obs = ReplayBuffer.from_state(checkpoint["buffer"]).tensors(device=device)
        model.fit(*model_data(task, obs[:n], act[:n], next_obs[:n]), streams.train)
    return settings, model
