"""A finished or cut-off run directory's trained model, loaded for replanning (``runs.video``,
``runs.evaluate``)."""
from __future__ import annotations

import argparse
import sys
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pets_torch.buffer import ReplayBuffer, model_data
from pets_torch.dynamics import DynamicsModel
from pets_torch.loop import Streams, check_resumable
from pets_torch.precision import DTYPES, planning_dtype
from pets_torch.value import TerminalValue
from runs.argtypes import positive_int
from runs.launch.models import model_entry, one_xla_thread, use_cpu_threads
from runs.launch.owners import launcher_for
from runs.launch.presets import make_model
from runs.launch.settings import RunSettings, resolve
from runs.rundir.checkpoint import load_checkpoint
from runs.rundir.config import read_config
from runs.rundir.errors import RunFileError
from runs.rundir.names import CHECKPOINT, CONFIG, TRIALS
from runs.rundir.trials import read_trials

DTYPE_HELP = ("planning dtype of the model's matmuls: auto = the run's own, float32 where it "
              "was bfloat16 and this device has no bfloat16 hardware (default: %(default)s)")
"""``--dtype``'s help in the tools that replan a run (:func:`load_run_model`'s ``dtype``)."""


def add_model_flags(parser: argparse.ArgumentParser, dtype: bool = True) -> None:
    """The flags of every tool that loads a run's model: ``--threads`` and, for those that
    plan with it, ``--dtype`` (:func:`load_run_model`'s)."""
    parser.add_argument("--threads", type=positive_int, default=None,
                        help="CPU threads for torch; 1 keeps an epinet's XLA work on one thread too")
    if dtype:
        parser.add_argument("--dtype", default="auto", choices=("auto", *DTYPES), help=DTYPE_HELP)


def use_run_threads(threads: int | None, run_dir: Path) -> None:
    """Set the threads ``--threads`` asks for before ``run_dir``'s model is loaded, XLA's too
    where that model computes with JAX (:func:`runs.launch.models.one_xla_thread`)."""
    use_cpu_threads(threads, one_xla_thread(threads, run_model_name(run_dir)))


def run_model_name(run_dir: Path) -> str | None:
    """The model a run directory's ``config.json`` names, or None where it has none readable
    (the command's own checks say why, after the threads are set)."""
    try:
        model = read_config(run_dir / CONFIG).get("model")
    except (RunFileError, OSError):
        return None
    return model if isinstance(model, str) else None


def _fit_sizes(run_dir: Path, trial: int) -> list[int]:
    """The data of the fits of trials 1..``trial``, in transitions (the ``env_steps`` of trials
    0..``trial - 1``); ValueError naming ``--trial`` when the run ends before it."""
    steps = {int(row["trial"]): int(row["env_steps"]) for row in read_trials(run_dir / TRIALS)}
    if not all(t in steps for t in range(trial)):
        last = max(steps, default=-1)
        raise ValueError(f"--trial {trial}: {run_dir} has trials 0-{last}, and trial T's model is "
                         f"fitted on the trials before T, so T is one of 1..{last + 1} "
                         f"({last + 1}: the model fitted after its last trial)")
    return [steps[t] for t in range(trial)]


def run_dtype(config: dict[str, Any]) -> str:
    """The planning dtype a run's ``config.json`` says it planned in (float32 before the
    setting existed)."""
    return (config.get("model_config") or {}).get("planning_dtype", "float32")


def model_changes(text: str, config: Any) -> dict[str, float | int]:
    """``key=value,...`` -> the changes of numeric fields of the model config ``config`` (a
    dataclass), each value read as its field's type; ValueError with one line naming a key
    that is not such a field, or a value that is not a number of the field's type."""
    numeric = {f.name: type(getattr(config, f.name)) for f in fields(config)
               if type(getattr(config, f.name)) in (int, float)}
    changes: dict[str, float | int] = {}
    for item in (t for t in text.split(",") if t):
        key, sep, value = item.partition("=")
        if key not in numeric or not sep:
            raise ValueError(f"--set '{text}': '{item}' is not key=value with key a numeric "
                             f"setting of {type(config).__name__}: {', '.join(sorted(numeric))}")
        try:
            changes[key] = numeric[key](value)
        except ValueError:
            raise ValueError(f"--set '{text}': {key}={value} is not a number of type "
                             f"{numeric[key].__name__}") from None
    return changes


def load_run_model(run_dir: Path, trial: int | None = None, device: str | None = None,
                   data_dir: Path | None = None, dtype: str = "auto",
                   changes: str = "") -> tuple[RunSettings, DynamicsModel]:
    """``(settings, model)`` of a run directory: its command line resolved as ``--resume``
    would (but for the planning dtype, below), and the model as :func:`replay` uses it, on
    ``device`` (default: the run's).

    The model plans in ``dtype``; ``auto`` is the run's own planning dtype, float32 where it
    was bfloat16 and ``device`` has no bfloat16 matmuls in hardware
    (:func:`pets_torch.precision.planning_dtype`). Training is float32 in every dtype, so the
    replayed fits below do not depend on it.

    The model is the checkpoint's, or with ``trial`` the run's training replayed up to trial
    ``trial``: from the run's own initialisation and training stream, one fit per trial on the
    transitions collected before it, each starting from the weights of the last, as the run
    trained. On the run's device and thread count that is trial ``trial``'s model bit for bit.
    With ``data_dir`` (another run of the same task) the same fits are made on that run's
    transitions, trial by trial: up to its trial ``trial``, or through all its trials and one
    more fit on all its transitions. ``changes`` (``key=value,...``, :func:`model_changes`)
    replays the fits with those model settings changed: no longer the run's model, but what it would have been (it
    needs ``trial``; the settings come back changed). ValueError with one line for a
    ``data_dir`` of another task or without a checkpoint, a ``trial`` past the end of the
    data's run, ``changes`` without ``trial`` or that the model config cannot take, or a run
    whose saved command line does not resolve today (a reward that no longer imports)."""
    config = read_config(run_dir / CONFIG)
    if data_dir is not None:
        if not ((data_dir / CHECKPOINT).is_file() and (data_dir / CONFIG).is_file()):
            raise ValueError(f"--data {data_dir}: no {CHECKPOINT} and {CONFIG} (not a run directory?)")
        theirs = read_config(data_dir / CONFIG)
        if (theirs["task"], theirs["env_id"]) != (config["task"], config["env_id"]):
            raise ValueError(f"--data {data_dir}: a run of {theirs['task']} ({theirs['env_id']}), "
                             f"not of {config['task']} ({config['env_id']}) as {run_dir} is")
    device = device or config.get("device")
    if not isinstance(device, str):
        raise RunFileError(f"{run_dir / CONFIG}: not a run's config (no \"device\")")
    # the checkpoint whose model or transitions are used, read before any model is built
    checkpoint = _checkpoint(data_dir or run_dir, device)
    if dtype == "auto":
        dtype = planning_dtype(run_dtype(config), device)
        if dtype != run_dtype(config):
            print(f"note: planning in {dtype}, not the run's {run_dtype(config)}: {device} has "
                  "no bfloat16 matmuls in hardware; pass --dtype bfloat16 to plan in bfloat16 "
                  "anyway (emulated, many times slower)", file=sys.stderr)
    # the run's own settings, from its config.json, as --resume reads them; an error is this
    # tool's one line, not the launcher's exit
    settings = resolve(launcher_for(config["task"]), ["--resume", str(run_dir), "--dtype", dtype],
                       raising=True)
    if changes:
        if trial is None:
            raise ValueError(f"--set '{changes}' changes the model whose fits are replayed, and "
                             "a checkpoint's model has none: give a trial")
        config = settings.preset.model_config(settings.model)
        config = replace(config, **model_changes(changes, config))
        settings = replace(settings, preset=replace(
            settings.preset, **{model_entry(settings.model).preset_field: config}))
    task = settings.task
    streams = Streams.from_seed(settings.seed, device)  # the run's own model initialisation
    model = make_model(settings.model, task, settings.preset, streams, device)
    if data_dir is None and trial is None:
        model.set_state(checkpoint["model"])
        return settings, model
    data_dir = data_dir or run_dir
    rows = len(read_trials(data_dir / TRIALS))
    # trial t's fit is on the env_steps of trial t - 1; with no trial, every trial's fit and
    # then one on all the data's transitions (the fit its next trial would have planned with)
    sizes = _fit_sizes(data_dir, rows if trial is None else trial)
    obs, act, next_obs = ReplayBuffer.from_state(checkpoint["buffer"]).tensors(device=device)
    for n in sizes:
        model.fit(*model_data(task, obs[:n], act[:n], next_obs[:n]), streams.train)
    return settings, model


def load_run_value(run_dir: Path, settings: RunSettings, device: str | None = None,
                   trial: int | None = None, data_dir: Path | None = None
                   ) -> TerminalValue | None:
    """The terminal value V the run's planner adds at the horizon's end, as its checkpoint
    holds it (fitted before the trial after its last), on ``device``; None for a run without
    one. ValueError (one line) for a value run with ``trial`` or ``data_dir``: the checkpoint
    keeps only its last V, and replaying the model's fits does not make the V of another."""
    config = settings.preset.planner.terminal_value
    if config is None:
        return None
    if trial is not None or data_dir is not None:
        given = f"--trial {trial}" if trial is not None else f"--data {data_dir}"
        raise ValueError(f"{given}: {run_dir} plans with a terminal value, which its checkpoint "
                         "keeps only as fitted after its last trial; leave it out to use the "
                         "checkpoint's model and value")
    device = device or settings.device
    # the parameters are the checkpoint's: the generator of their initial draw does not matter
    value = TerminalValue(settings.task, config, torch.Generator(device), device)
    state = _checkpoint(run_dir, device).get("value")
    if state is None:
        raise RunFileError(f"{run_dir / CHECKPOINT}: holds no terminal value, which the run "
                           "plans with")
    value.set_state(state)
    return value


def _checkpoint(run_dir: Path, device: str) -> dict[str, Any]:
    """``run_dir``'s checkpoint, loaded safely (:func:`runs.rundir.load_checkpoint`);
    RunFileError (one line) unless it is one this version can use."""
    path = run_dir / CHECKPOINT
    checkpoint = load_checkpoint(path, map_location=device)
    try:
        check_resumable(checkpoint)
    except ValueError as err:
        raise RunFileError(f"{path}: {err}") from None
    return checkpoint


def state_arrays(state: Any) -> list[np.ndarray]:
    """Every array of a model's ``get_state()`` checkpoint (nested dicts in key order, lists),
    as numpy: two models are the same bit for bit when these are equal one by one."""
    if isinstance(state, dict):
        return [x for k in sorted(state) for x in state_arrays(state[k])]
    if isinstance(state, (list, tuple)):
        return [x for v in state for x in state_arrays(v)]
    return [np.asarray(state.detach().cpu() if isinstance(state, torch.Tensor) else state)]
