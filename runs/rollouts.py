"""Where the planner goes: a run's model against the simulator along the planner's own elites.

At ``--states`` evenly spaced steps of trial T's episode (from the run's buffer), trial T's model
(the run's fits replayed up to T, as ``runs.evaluate --trial`` makes it) plans with the run's own
planner, and its final CEM elites are rolled out twice: through the model as the planner does
under TS-infinity (K particles per elite, one index each for the whole horizon, no aleatoric
noise unless ``--noise``: the spread is the epistemic one) and through the MuJoCo simulator from
the state the observation stands for (pets_torch/rollout_check.py). Per state, a table gives at
chosen steps the mean error of the predicted mean, the mean predicted spread (both in stds of
the data the model was fitted on), their ratio (about 1 when the spread is as large as the
error) and their correlation across the elites. Both models go through one code path.

Each plan starts cold (from the middle of the action range), not from the warm start the run
had at that step. The pusher's object velocity is not in its observation: the real rollout
starts from the run's state replayed from the episode's first observation (where the object
rests) along its recorded actions when the replay reproduces the recorded observation, and
otherwise from the observation with the object at rest, which the output says.

``python -m runs.rollouts RUN_DIR --trial T [--states N] [--out DIR]``
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pets_torch.buffer import ReplayBuffer
from pets_torch.mpc import MPCPlanner
from pets_torch.rollout_check import (
    PARTIAL_OBSERVATION_TASKS,
    RolloutCheck,
    check_rollouts,
    data_scale,
    decoded_state,
    replayed_state,
)
from pets_torch.simulator_model import SIMULATED_TASKS, SimulatorModel
from runs.argtypes import (
    ToolParser,
    command,
    positive_int,
    positive_ints,
    write_out,
)
from runs.inspect.run_model import add_model_flags, load_run_model, load_run_value, use_run_threads
from runs.rundir.checkpoint import load_checkpoint
from runs.rundir.config import read_config
from runs.rundir.errors import RunFileError
from runs.rundir.names import CHECKPOINT, CONFIG, TRIALS
from runs.rundir.png import save_figure
from runs.rundir.trials import read_trials

REPLAY_TOLERANCE = 1e-3
"""Largest deviation, in stds of the data per dimension, of a replayed observation from the
recorded one for the replayed state to stand for the run's."""


DECODED = "the state the observation stands for"
REPLAYED = "the run's own state, replayed from the episode's start"
AT_REST = ("the observation with the object at rest (replaying the episode did not reproduce "
           "the observation)")


@dataclass(frozen=True)
class StateCheck:
    """One state of the episode and its elites' check."""

    step: int
    """The step of trial T's episode the state is at."""
    start: str
    """Where the real rollouts started, in words: :data:`DECODED`, :data:`REPLAYED` or
    :data:`AT_REST`."""
    elites: int
    """Elite sequences compared."""
    check: RolloutCheck


def episode_rows(run_dir: Path, trial: int) -> tuple[int, int]:
    """Buffer rows ``[lo, hi)`` of trial ``trial``'s episode; ValueError (one line) where the
    run has no such episode."""
    path = run_dir / TRIALS
    try:
        steps = {int(r["trial"]): int(r["env_steps"]) for r in read_trials(path)}
    except OSError as err:
        raise RunFileError(f"{path}: cannot read it ({err.strerror or err})") from None
    except (KeyError, TypeError, ValueError):
        raise RunFileError(f"{path}: not a run's trials (no integer trial and env_steps)") from None
    last = max(steps, default=-1)
    if trial not in steps or trial - 1 not in steps:
        raise ValueError(f"--trial {trial}: {run_dir} has the episodes of trials 1..{last}")
    return steps[trial - 1], steps[trial]


def check_run(run_dir: Path, trial: int, states: int, particles: int | None = None,
              noise: bool = False, seed: int = 0, dtype: str = "auto") -> list[StateCheck]:
    """Trial ``trial``'s model checked at ``states`` evenly spaced steps of its episode (see
    the module docstring); ``seed`` drives each state's planning and particles."""
    config = read_config(run_dir / CONFIG)
    if config["task"] not in SIMULATED_TASKS:
        raise ValueError(f"{run_dir}: task {config['task']} has no simulator to compare with "
                         f"(one of {', '.join(SIMULATED_TASKS)})")
    lo, hi = episode_rows(run_dir, trial)
    settings, model = load_run_model(run_dir, trial=trial, dtype=dtype)
    # the planner of the run's training episodes, which the trial's were
    task, device = settings.task, settings.device
    planner_config = settings.preset.planner.for_training()
    value = load_run_value(run_dir, settings, device, trial)  # a value run: one line, refused
    buffer = ReplayBuffer.from_state(load_checkpoint(run_dir / CHECKPOINT, "cpu")["buffer"])
    obs, act, _ = buffer.tensors()
    scale = data_scale(obs[:lo])  # what the trial's model was fitted on
    sim = SimulatorModel(task)
    picks = sorted({int(k) for k in np.linspace(0, hi - lo - 1, states).round()})
    results = []
    try:
        for i, k in enumerate(picks):
            o = obs[lo + k]
            gen = torch.Generator(device).manual_seed(seed + i)
            planner = MPCPlanner(task, model, planner_config, gen, device, value)
            planner.act(o.numpy())
            assert planner.last_plan is not None and planner.last_plan.elites is not None
            elites = planner.last_plan.elites
            start, how = decoded_state(sim, o), DECODED
            if task.name in PARTIAL_OBSERVATION_TASKS:
                state, seen = replayed_state(sim, obs[lo], act[lo:lo + k])
                gap = np.abs(seen - o.double().numpy())[scale.numpy() > 0]
                if float((gap / scale.numpy()[scale.numpy() > 0]).max()) <= REPLAY_TOLERANCE:
                    start, how = state, REPLAYED
                else:
                    how = AT_REST
            check = check_rollouts(task, model, sim, o.to(device), elites, scale, gen,
                                   particles or planner_config.num_particles, noise, start)
            results.append(StateCheck(k, how, elites.shape[0], check))
    finally:
        sim.close()
    return results


def _num(x: float) -> str:
    return "–" if math.isnan(x) else ("inf" if math.isinf(x) else f"{x:.3g}")


def format_state(r: StateCheck, steps: Sequence[int]) -> str:
    """A markdown table of one state: per chosen step (those within the horizon), mean error,
    mean spread, their ratio and their correlation across the elites."""
    c = r.check
    h = c.error.shape[1]
    shown = [t for t in steps if t <= h] or [h]
    lines = [f"state at step {r.step}: {r.elites} elites, {c.num_particles} particles, "
             f"{'with' if c.noise else 'no'} aleatoric noise, real rollout from {r.start}; "
             f"correlation over (elite, step) {_num(c.correlation)} "
             f"(rank {_num(c.rank_correlation)})", "",
             "| step | error | spread | error / spread | correlation |",
             "| ---: | ---: | ---: | ---: | ---: |"]
    for t in shown:
        lines.append(f"| {t} | {_num(float(c.error_by_step[t - 1]))} | "
                     f"{_num(float(c.spread_by_step[t - 1]))} | "
                     f"{_num(float(c.ratio_by_step[t - 1]))} | "
                     f"{_num(float(c.step_correlation[t - 1]))} |")
    return "\n".join(lines)


def _json_list(values: torch.Tensor) -> list[float | None]:
    return [float(v) if math.isfinite(float(v)) else None for v in values.flatten()]


def _json_float(x: float) -> float | None:
    return x if math.isfinite(x) else None


def as_json(run_dir: Path, trial: int, results: Sequence[StateCheck]) -> dict[str, Any]:
    """Every number of the check, per state and step (NaN and inf as null)."""
    return {"run_dir": str(run_dir), "trial": trial,
            "scale": _json_list(results[0].check.scale) if results else [],
            "states": [{"step": r.step, "start": r.start, "elites": r.elites,
                        "particles": r.check.num_particles, "noise": r.check.noise,
                        "correlation": _json_float(r.check.correlation),
                        "rank_correlation": _json_float(r.check.rank_correlation),
                        "error_by_step": _json_list(r.check.error_by_step),
                        "spread_by_step": _json_list(r.check.spread_by_step),
                        "ratio_by_step": _json_list(r.check.ratio_by_step),
                        "step_correlation": _json_list(r.check.step_correlation),
                        "error": [_json_list(row) for row in r.check.error],
                        "spread": [_json_list(row) for row in r.check.spread]}
                       for r in results]}


def plot(results: Sequence[StateCheck], path: Path, title: str) -> Path:
    """``path``: mean error (solid) and mean spread (dashed) against the step, one colour per
    state."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    positive = True
    for i, r in enumerate(results):
        err, spread = r.check.error_by_step.numpy(), r.check.spread_by_step.numpy()
        steps = np.arange(1, len(err) + 1)
        colour = f"C{i % 10}"
        ax.plot(steps, err, "-", color=colour, label=f"state at step {r.step}: error")
        ax.plot(steps, spread, "--", color=colour, label=f"state at step {r.step}: spread")
        positive = positive and bool((err > 0).all() and (spread > 0).all())
    if positive:  # errors span decades over a horizon; a log axis needs every value > 0
        ax.set_yscale("log")
    return save_figure(fig, ax, path, "step of the rollout", "stds of the data (rms over dimensions)",
                       title, title_size=9, legend_size=7)


def build_parser() -> ToolParser:
    p = ToolParser(prog="python -m runs.rollouts", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                   help="a run directory (config.json, argv.json, trials.csv, checkpoint.pt)")
    p.add_argument("--trial", type=positive_int, required=True, metavar="T",
                   help="check trial T's model at states of trial T's episode")
    p.add_argument("--states", type=positive_int, default=3, metavar="N",
                   help="evenly spaced states of the episode (default: %(default)s)")
    p.add_argument("--steps", type=positive_ints, default=(1, 5, 10, 25), metavar="T,T,...",
                   help="rollout steps the tables show (default: 1,5,10,25; the plot and "
                   "the JSON have every step)")
    p.add_argument("--particles", type=positive_int, default=None, metavar="K",
                   help="particles per elite (default: the run's planner's)")
    p.add_argument("--noise", action="store_true",
                   help="draw the aleatoric noise every step, as the planner does (default: "
                   "each index's mean, so the spread is the epistemic one)")
    p.add_argument("--seed", type=int, default=0, help="planning and particles (default: 0)")
    add_model_flags(p)
    p.add_out("--out", kind="dir", default=None,
              help="write rollouts.md, rollouts.json and rollouts.png into this directory")
    return p


def main(argv: Sequence[str] | None = None) -> list[StateCheck]:
    p = build_parser()
    args = p.parse_args(argv)
    if not ((args.run_dir / CHECKPOINT).is_file() and (args.run_dir / CONFIG).is_file()):
        p.error(f"{args.run_dir}: no {CHECKPOINT} and {CONFIG} (not a run directory?)")
    use_run_threads(args.threads, args.run_dir)
    try:
        steps = sorted(set(args.steps))
        results = check_run(args.run_dir, args.trial, args.states, args.particles, args.noise,
                            args.seed, args.dtype)
    except (ValueError, RunFileError) as err:
        p.error(str(err))
    text = "\n\n".join(format_state(r, steps) for r in results)
    print(f"model: {args.run_dir}'s, its fits replayed up to trial {args.trial}; errors and "
          "spreads in stds of the data it was fitted on\n")
    print(text)
    if args.out is not None:
        write_out(p.prog, args.out, lambda: _write(args.out, text, args.run_dir, args.trial, results))
    return results


def _write(out: Path, text: str, run_dir: Path, trial: int, results: list[StateCheck]) -> None:
    """``--out``'s directory: the tables, the JSON and the plot."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "rollouts.md").write_text(text + "\n")
    (out / "rollouts.json").write_text(json.dumps(as_json(run_dir, trial, results), indent=1) + "\n")
    plot(results, out / "rollouts.png", f"{run_dir.name}, trial {trial}: error (solid), spread (dashed)")


console = command(main)
"""The console script ``pets-rollouts``: :func:`main`, its return value kept from the exit status."""


if __name__ == "__main__":
    console()
