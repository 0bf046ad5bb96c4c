"""The shared command line of the task launchers (``python -m runs.cartpole`` and siblings)."""
from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path
from typing import Callable, Sequence

import torch

from pets_torch.dynamics import DynamicsModel
from pets_torch.ensemble import ProbabilisticEnsemble
from pets_torch.loop import Streams, run_pets
from pets_torch.cem import OPTIMIZERS
from pets_torch.mpc import PROPAGATIONS
from pets_torch.tasks import make_task
from pets_torch.tasks.task import Task
from runs.presets import PRESET_NAMES, Preset, get_preset
from runs.results import TrialLog, jsonable, new_run_dir, plot_learning_curve, write_config

MODELS = ("ensemble", "epinet")
CHECKPOINT = "checkpoint.pt"
"""Saved after every trial in the run directory; what ``--resume`` continues from."""


class CleanParser(argparse.ArgumentParser):
    """argparse whose errors are one line on stderr and exit code 2 (no usage dump)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _at_least(cast: Callable[[str], float], minimum: float, kind: str) -> Callable[[str], float]:
    """An argparse type: ``cast(text)``, at least ``minimum``; errors name the bad value."""

    def parse(text: str):
        try:
            value = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not {kind}") from None
        if not value >= minimum:  # also rejects NaN
            raise argparse.ArgumentTypeError(f"{value} must be >= {minimum}")
        return value

    return parse


_positive_int = _at_least(int, 1, "an integer")
_nonnegative_int = _at_least(int, 0, "an integer")
_nonnegative_float = _at_least(float, 0, "a number")


def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"'{text}' must be finite")
    return value


def _int_tuple(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a comma-separated list of integers") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"'{text}' must list widths >= 1")
    return values


def build_parser(prog: str, envs: dict[str, str], default_env: str) -> CleanParser:
    """The launcher flags; ``envs`` maps task names to one-line descriptions."""
    env_help = "; ".join(f"{k}: {v}" for k, v in envs.items())
    p = CleanParser(prog=prog, description="Run PETS (probabilistic ensembles with trajectory "
                    "sampling) and write trials.csv, config.json and learning_curve.png.")
    p.add_argument("--model", default="ensemble", choices=MODELS,
                   help="dynamics model: ensemble = PyTorch probabilistic ensemble of B members; "
                   "epinet = JAX epinet (one base network plus an index-conditioned epinet) called "
                   "through the DLPack bridge (default: %(default)s)")
    p.add_argument("--propagation", default=None, choices=PROPAGATIONS,
                   help="trajectory sampling: ts1 redraws each particle's epistemic index every step, "
                   "tsinf keeps it for the whole plan, expectation propagates the mean over indices "
                   "(default: the preset's, tsinf)")
    p.add_argument("--trials", type=_positive_int, default=None,
                   help="MPC trials after the random-action rollout (default: the preset's)")
    p.add_argument("--seed", type=_nonnegative_int, default=0,
                   help="one seed for env, model init, training and planning (default: %(default)s)")
    p.add_argument("--preset", default="fast", choices=PRESET_NAMES,
                   help="fast: tuned for a 2-core CPU; paper: the PETS paper's hyperparameters "
                   "(GPU-sized) (default: %(default)s)")
    p.add_argument("--env", default=default_env, choices=tuple(envs),
                   help=f"task variant ({env_help}) (default: %(default)s)")
    p.add_argument("--out", type=Path, default=Path("results"),
                   help="parent directory; each run makes a fresh subdirectory (default: %(default)s)")
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"),
                   help="torch device for model and planner (default: %(default)s)")
    p.add_argument("--optimizer", default="cem", choices=OPTIMIZERS,
                   help="action-sequence optimiser: cem = the PETS paper's cross-entropy method; "
                   "icem = iCEM (Pinneri et al. 2020: coloured-noise samples, a population that "
                   "shrinks each iteration, elites kept into the next iteration and the next "
                   "step), with the preset's iCEM settings (default: %(default)s)")
    p.add_argument("--population", type=_positive_int, default=None,
                   help="CEM candidates per iteration (elites stay a tenth) (default: the preset's)")
    p.add_argument("--particles", type=_positive_int, default=None,
                   help="particles per candidate, a multiple of the ensemble size (default: the preset's)")
    p.add_argument("--horizon", type=_positive_int, default=None,
                   help="planning horizon in steps (default: the preset's)")
    p.add_argument("--replan-every", type=_positive_int, default=None, metavar="K",
                   help="run CEM every K steps and execute K actions of each plan (default: the "
                   "preset's; 1, as in PETS, except mountain car's fast preset)")
    p.add_argument("--epochs", type=_positive_int, default=None,
                   help="model training epochs per trial (default: the preset's)")
    p.add_argument("--max-train-steps", type=_positive_int, default=None, metavar="N",
                   help="cap each trial's model training at N gradient steps per member, so "
                   "training stops growing with the data (default: the preset's; 2500 for the "
                   "fast presets, none for paper)")
    p.add_argument("--epistemic-bonus", type=_float, default=0.0, metavar="BETA",
                   help="add BETA * epistemic uncertainty (JSD over the model's indices) to the "
                   "planning reward at every step of every particle; > 0 explores, < 0 is "
                   "risk-averse (default: %(default)s, plain PETS)")
    p.add_argument("--eval-every", type=_nonnegative_int, default=0, metavar="N",
                   help="every N trials also run an evaluation episode planned without the bonus, "
                   "logged as eval_return and not added to the data (default: 0, never)")
    p.add_argument("--index-dim", type=_positive_int, default=None,
                   help="epinet: dimension d of the epistemic index z ~ N(0, I_d) (default: the preset's, 8)")
    p.add_argument("--prior-scale", type=_nonnegative_float, default=None,
                   help="epinet: scale of the fixed random prior network; sets the epistemic spread "
                   "away from the data (default: the preset's: 1.0, 0.1 for the pushers' fast one)")
    p.add_argument("--epinet-hidden", type=_int_tuple, default=None,
                   help="epinet: hidden widths of the epinet and its prior, e.g. 15,15 (default: the preset's)")
    p.add_argument("--episode-length", type=_positive_int, default=None,
                   help="override the task's episode length (for quick tries)")
    p.add_argument("--threads", type=_positive_int, default=None,
                   help="CPU threads for torch (default: all cores for the ensemble; 1 for the "
                   "epinet, whose torch side is only small elementwise work and whose spinning "
                   "OpenMP threads would otherwise steal the cores from XLA's pool)")
    p.add_argument("--resume", type=Path, default=None, metavar="RUN_DIR",
                   help="continue a killed run from its last finished trial, with its own saved "
                   "flags (other flags are ignored); same results as an uninterrupted run on CPU")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return p


def resolve_preset(args: argparse.Namespace, preset: Preset) -> Preset:
    """Apply command-line overrides to a preset."""
    planner, cem = preset.planner, preset.optimizer(args.optimizer)
    if args.population is not None:
        cem = replace(cem, population=args.population, elites=max(1, args.population // 10))
    horizon = args.horizon or planner.horizon
    planner = replace(
        planner,
        cem=cem,
        propagation=args.propagation or planner.propagation,
        num_particles=args.particles or planner.num_particles,
        horizon=horizon,
        epistemic_bonus=args.epistemic_bonus,
        # a preset's replan interval shrinks to fit a shorter --horizon; an explicit one must fit
        replan_every=args.replan_every or min(planner.replan_every, horizon),
    )
    ensemble, epinet = preset.ensemble, preset.epinet
    if args.epochs is not None:
        ensemble, epinet = replace(ensemble, epochs=args.epochs), replace(epinet, epochs=args.epochs)
    if args.max_train_steps is not None:
        ensemble = replace(ensemble, max_train_steps=args.max_train_steps)
        epinet = replace(epinet, max_train_steps=args.max_train_steps)
    epinet = replace(
        epinet,
        index_dim=args.index_dim or epinet.index_dim,
        prior_scale=epinet.prior_scale if args.prior_scale is None else args.prior_scale,
        epinet_hidden=args.epinet_hidden or epinet.epinet_hidden,
    )
    return replace(preset, planner=planner, ensemble=ensemble, epinet=epinet,
                   trials=args.trials or preset.trials)


def default_threads(model_name: str) -> int | None:
    """torch threads for a model when ``--threads`` is not given: one for the epinet, whose
    torch side is small elementwise work (spinning OpenMP threads would take the cores from
    XLA's pool: 310 vs 380 ms per fast-preset action here); all cores otherwise."""
    return 1 if model_name == "epinet" else None


def make_model(name: str, task: Task, preset: Preset, streams: Streams, device: str) -> DynamicsModel:
    """The dynamics model ``name`` sized for ``task``."""
    if name == "ensemble":
        return ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim, preset.ensemble,
                                     streams.init, device)
    if name == "epinet":
        from bridge import EpinetDynamics  # imports jax: only when asked for

        seed = int(torch.randint(2**31, (1,), generator=streams.init, device=streams.init.device))
        return EpinetDynamics(task.model_in_dim, task.model_out_dim, preset.epinet, seed, device)
    raise ValueError(f"model '{name}' is not one of {', '.join(MODELS)}")


def resolve_task_and_preset(args: argparse.Namespace) -> tuple[Task, Preset]:
    """The task and preset a parsed command line asks for, overrides applied."""
    task = make_task(args.env)
    if args.episode_length is not None:
        task = replace(task, episode_length=args.episode_length)
    return task, resolve_preset(args, get_preset(args.env, args.preset))


def run_settings(args: argparse.Namespace, task: Task, preset: Preset) -> dict:
    """Every resolved setting of a run: what ``config.json`` holds."""
    return {"task": task.name, "env_id": task.env_id, "model": args.model,
            "preset": args.preset, "seed": args.seed, "device": args.device,
            "episode_length": task.episode_length, "trials": preset.trials,
            "eval_every": args.eval_every,
            "planner": preset.planner,
            "model_config": preset.ensemble if args.model == "ensemble" else preset.epinet}


def resolved_settings(prog: str, envs: dict[str, str], default_env: str,
                      argv: Sequence[str]) -> dict:
    """``run_settings`` for ``argv`` as ``config.json`` would hold them today, without running.

    The compare tool checks a finished run against this, so a run made under an older preset
    is not mistaken for one made under the current one."""
    parser = build_parser(prog, envs, default_env)
    args = parser.parse_args(argv)
    try:
        task, preset = resolve_task_and_preset(args)
    except ValueError as err:  # as main reports it: one line, exit code 2
        parser.error(str(err))
    return json.loads(json.dumps(jsonable(run_settings(args, task, preset))))


def main(prog: str, envs: dict[str, str], default_env: str, argv: Sequence[str] | None = None,
         on_start: Callable[[Path], None] | None = None) -> Path:
    """Parse flags, run PETS, write the run directory; returns its path.

    ``on_start(run_dir)`` runs once the directory exists (the compare tool tags its runs)."""
    parser = build_parser(prog, envs, default_env)
    args = parser.parse_args(argv)
    resume_dir, checkpoint = args.resume, None
    if resume_dir is not None:
        saved = resume_dir / "argv.json"
        ckpt = resume_dir / CHECKPOINT
        if not saved.is_file() or not ckpt.is_file():
            parser.error(f"--resume {resume_dir}: not a run directory with argv.json and {CHECKPOINT}")
        no_progress = args.no_progress
        args = parser.parse_args(json.loads(saved.read_text()))
        args.no_progress = no_progress or args.no_progress
        checkpoint = torch.load(ckpt, weights_only=False)
    threads = args.threads if args.threads is not None else default_threads(args.model)
    if threads is not None:
        torch.set_num_threads(threads)
    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: no CUDA device is available here; use --device cpu")
    try:
        task, preset = resolve_task_and_preset(args)
        streams = Streams.from_seed(args.seed, args.device)
        model = make_model(args.model, task, preset, streams, args.device)
        if preset.planner.propagation != "expectation":  # fail now, not at the first plan
            model.sample_index(1, preset.planner.num_particles, torch.Generator(args.device))
    except ValueError as err:  # configs validate themselves; report as a CLI error
        parser.error(str(err))

    bonus = f"-bonus{args.epistemic_bonus:g}" if args.epistemic_bonus else ""
    name = f"{task.name}-{args.model}-{preset.planner.propagation}{bonus}-{args.preset}-s{args.seed}"
    if resume_dir is not None:
        run_dir = resume_dir
    else:
        run_dir = new_run_dir(args.out, name)
        (run_dir / "argv.json").write_text(json.dumps(_given_argv(argv)))
    write_config(run_dir, run_settings(args, task, preset))
    if on_start is not None:
        on_start(run_dir)
    log = TrialLog(run_dir, None if checkpoint is None else checkpoint["trial"])
    total_steps = task.episode_length * (preset.trials + 1)
    bar = _progress(total_steps, disable=args.no_progress)

    def on_trial(r) -> None:
        log(r)
        bar.set_postfix_str(f"trial {r.trial}/{preset.trials} return {r.ret:.1f}")

    if checkpoint is not None:
        bar.update(task.episode_length * (checkpoint["trial"] + 1))

    def save(state: dict) -> None:
        # Write then rename: a kill during the save leaves the previous checkpoint intact.
        tmp = run_dir / (CHECKPOINT + ".tmp")
        torch.save(state, tmp)
        os.replace(tmp, run_dir / CHECKPOINT)

    try:
        run_pets(task, model, preset.planner, preset.trials, streams, args.device,
                 on_trial=on_trial, on_step=lambda: bar.update(1), eval_every=args.eval_every,
                 save_checkpoint=save, resume=checkpoint)
    except KeyboardInterrupt:
        bar.close()
        print(f"interrupted; finished trials are in {run_dir / 'trials.csv'}", file=sys.stderr)
        plot_learning_curve(run_dir, name)
        raise SystemExit(130)
    bar.close()
    plot_learning_curve(run_dir, name)
    print(f"results: {run_dir}")
    return run_dir


def _given_argv(argv: Sequence[str] | None) -> list[str]:
    return list(sys.argv[1:] if argv is None else argv)


def _progress(total: int, disable: bool):
    from tqdm import tqdm

    return tqdm(total=total, unit="step", disable=disable, dynamic_ncols=True)
