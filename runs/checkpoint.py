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
    rows = read_trials(run_dir / "trials.csv")
    for row in rows:
        if int(row["trial"]) == trial - 1:
            return int(row["env_steps"])
    last = max((int(row["trial"]) for row in rows), default=-1)
    raise ValueError(f"--trial {trial}: the trials.csv of {run_dir} ends at trial {last}, so "
                     f"--trial must be in 1..{last + 1}")


def load_run_model(run_dir: Path, trial: int | None = None, device: str | None = None,
                   data_dir: Path | None = None) -> tuple[RunSettings, DynamicsModel]:
    """``(settings, model)`` of a run directory: its command line resolved as ``--resume``
    would, and the model as :func:`replay` uses it, on ``device`` (default: the run's).

    The model is the checkpoint's; with ``trial``, one refit from the run's own initialisation
    on the transitions collected before trial ``trial``; with ``data_dir`` (another run of the
    same task), one refit the same way on that run's transitions: all of them, or those before
    its trial ``trial``. ValueError with one line for a ``data_dir`` of another task or
    without a checkpoint."""
    config = json.loads((run_dir / CONFIG).read_text())
    settings = resolve(launcher_for(config["task"]), json.loads((run_dir / ARGV).read_text()))
    device = device or settings.device
    task = settings.task
    streams = Streams.from_seed(settings.seed, device)  # the run's own model initialisation
    model = make_model(settings.model, task, settings.preset, streams, device)
    checkpoint = torch.load(run_dir / CHECKPOINT, map_location=device, weights_only=False)
    if data_dir is not None:
        source = data_dir / CHECKPOINT
        if not (source.is_file() and (data_dir / CONFIG).is_file()):
            raise ValueError(f"--data {data_dir}: no {CHECKPOINT} and {CONFIG} (not a run "
                             "directory?)")
        theirs = json.loads((data_dir / CONFIG).read_text())
        if (theirs["task"], theirs["env_id"]) != (config["task"], config["env_id"]):
            raise ValueError(f"--data {data_dir}: a run of {theirs['task']} ({theirs['env_id']}), "
                             f"not of {config['task']} ({config['env_id']}) as {run_dir} is")
        data_checkpoint = torch.load(source, map_location=device, weights_only=False)
    elif trial is None:
        model.set_state(checkpoint["model"])
        return settings, model
    else:
        data_dir, data_checkpoint = run_dir, checkpoint
    obs, act, next_obs = ReplayBuffer.from_state(data_checkpoint["buffer"]).tensors(device=device)
    n = len(obs) if trial is None else _trial_start(data_dir, trial)
    model.fit(*model_data(task, obs[:n], act[:n], next_obs[:n]), streams.train)
    return settings, model
