"""The launchers' flags, defined once: their types, choices and help.

``python -m runs.<family>`` takes all of them (:func:`launcher_parser`); the tools that drive
the launchers (compare, reproduce) add the ones they pass on with :func:`add_flag`, so a value
is checked by the same type wherever it is typed.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from epinet_jax.config import EpinetConfig
from pets_torch.cem import OPTIMIZERS
from pets_torch.mpc import PROPAGATIONS, PlannerConfig
from pets_torch.precision import DTYPES
from runs.argtypes import (
    CleanParser,
    finite_float,
    nonnegative_float,
    nonnegative_int,
    positive_int,
    widths,
)
from runs.launch.launchers import Launcher
from runs.launch.models import MODELS
from runs.launch.presets import FAST_ICEM, FAST_MAX_TRAIN_STEPS, PRESET_NAMES


def model_name(text: str) -> str:
    """An argparse type: a registered model (:data:`runs.launch.models.MODELS`)."""
    if text not in MODELS:
        raise argparse.ArgumentTypeError(f"model '{text}' is not one of {', '.join(MODELS)}")
    return text


_FLAGS: dict[str, dict[str, Any]] = {
    "--model": dict(
        default="ensemble", choices=tuple(MODELS),
        help="dynamics model: " + "; ".join(f"{k} = {e.summary}" for k, e in MODELS.items())
        + " (default: %(default)s)"),
    "--propagation": dict(
        default=None, choices=PROPAGATIONS,
        help="trajectory sampling: ts1 redraws each particle's epistemic index every step, "
        "tsinf keeps it for the whole plan, expectation propagates the mean over indices "
        f"(default: the preset's, {PlannerConfig().propagation})"),
    "--trials": dict(
        type=positive_int, default=None,
        help="MPC trials after the random-action rollout (default: the preset's)"),
    "--seed": dict(
        type=nonnegative_int, default=0,
        help="one seed for env, model init, training and planning (default: %(default)s)"),
    "--preset": dict(
        default="fast", choices=PRESET_NAMES,
        help="fast: tuned for a 2-core CPU; paper: the PETS paper's hyperparameters "
        "(GPU-sized) (default: %(default)s)"),
    "--out": dict(
        type=Path, default=Path("results"),
        help="parent directory; each run makes a fresh subdirectory (default: %(default)s)"),
    "--device": dict(
        default="cpu", choices=("cpu", "cuda"),
        help="torch device for model and planner (default: %(default)s)"),
    "--optimizer": dict(
        default="cem", choices=OPTIMIZERS,
        help="action-sequence optimiser: cem = the PETS paper's cross-entropy method; "
        "icem = iCEM (Pinneri et al. 2020: coloured-noise samples, a population that "
        "shrinks each iteration, elites kept into the next iteration and the next "
        "step), with the preset's iCEM settings (default: %(default)s)"),
    "--noise-beta": dict(
        type=nonnegative_float, default=None, metavar="BETA",
        help="iCEM's noise exponent: candidates' power spectrum ~ 1/f^BETA along the horizon, "
        f"0 = white noise; needs --optimizer icem (default: the preset's iCEM, "
        f"{FAST_ICEM.noise_beta:g})"),
    "--population": dict(
        type=positive_int, default=None,
        help="CEM candidates per iteration (elites stay a tenth) (default: the preset's)"),
    "--particles": dict(
        type=positive_int, default=None,
        help="particles per candidate, a multiple of the ensemble size (default: the preset's)"),
    "--horizon": dict(
        type=positive_int, default=None, help="planning horizon in steps (default: the preset's)"),
    "--replan-every": dict(
        type=positive_int, default=None, metavar="K",
        help="run CEM every K steps and execute K actions of each plan (default: the "
        "preset's; 1, as in PETS, except mountain car's fast preset)"),
    "--epochs": dict(
        type=positive_int, default=None,
        help="model training epochs per trial (default: the preset's)"),
    "--max-train-steps": dict(
        type=nonnegative_int, default=None, metavar="N",
        help="cap each trial's model training at N gradient steps per member, so "
        "training stops growing with the data; 0 for no cap (default: the preset's; "
        f"{FAST_MAX_TRAIN_STEPS} for the fast presets, none for paper)"),
    "--epistemic-bonus": dict(
        type=finite_float, default=0.0, metavar="BETA",
        help="add BETA * epistemic uncertainty (JSD over the model's indices) to the "
        "planning reward at every step of every particle; > 0 explores, < 0 is "
        "risk-averse (default: %(default)s, plain PETS)"),
    "--eval-every": dict(
        type=nonnegative_int, default=0, metavar="N",
        help="every N trials also run an evaluation episode planned without the bonus, "
        "logged as eval_return and not added to the data (default: 0, never)"),
    "--index-dim": dict(
        type=positive_int, default=None,
        help="epinet: dimension d of the epistemic index z ~ N(0, I_d) (default: the "
        f"preset's, {EpinetConfig().index_dim})"),
    "--prior-scale": dict(
        type=nonnegative_float, default=None,
        help="epinet: scale of the fixed random prior network; sets the epistemic spread "
        "away from the data (default: the preset's; its config.json records it)"),
    "--epinet-hidden": dict(
        type=widths, default=None,
        help="epinet: hidden widths of the epinet and its prior, e.g. 15,15 (default: the preset's)"),
    "--episode-length": dict(
        type=positive_int, default=None,
        help="override the task's episode length (for quick tries)"),
    "--dtype": dict(
        default="auto", choices=("auto", *DTYPES),
        help="dtype of the models' matmuls when planning (training stays float32): auto = the "
        "preset's (bfloat16 in the fast presets), float32 on a device that does not multiply "
        "bfloat16 in hardware (AMX, AVX512-BF16 or a CUDA GPU), where torch emulates it many "
        "times slower (default: %(default)s)"),
    "--threads": dict(
        type=positive_int, default=None,
        help="CPU threads for torch (default: each model's: all cores for the ensemble; 1 for "
        "the epinet, whose torch side is only small elementwise work and whose spinning "
        "OpenMP threads would otherwise steal the cores from XLA's pool); 1 also keeps an "
        "epinet run's XLA work on one thread, unless XLA_FLAGS says otherwise"),
    "--resume": dict(
        type=Path, default=None, metavar="RUN_DIR",
        help="continue a killed run from its last finished trial, with its own saved "
        "flags (other flags are ignored); same results as an uninterrupted run on CPU. "
        "Refused when those flags resolve to other settings today than its config.json"),
    "--record-video": dict(
        type=nonnegative_int, default=0, metavar="N",
        help="render the episode of every N-th trial (N, 2N, ...) with MuJoCo's offscreen "
        "renderer to RUN_DIR/video_trialTTT.mp4; needs EGL or OSMesa, else one line says "
        "what to install and the run goes on without (default: 0, off)"),
    "--no-tensorboard": dict(
        action="store_true",
        help="do not write TensorBoard scalars to RUN_DIR/tensorboard (shown by "
        "tensorboard --logdir results)"),
    "--no-progress": dict(action="store_true", help="hide the progress bar"),
}
"""Every launcher flag but ``--env`` (whose choices are the launcher's) with its
``add_argument`` keywords, in ``--help`` order."""


def add_flag(parser: argparse.ArgumentParser | argparse._ArgumentGroup, name: str,
             **changes: Any) -> None:
    """Add launcher flag ``name`` to ``parser``; ``changes`` replace its keywords (another
    default, with the help that says so)."""
    parser.add_argument(name, **{**_FLAGS[name], **changes})


def launcher_parser(launcher: Launcher) -> CleanParser:
    """The flags of ``python -m runs.<family>``."""
    env_help = "; ".join(f"{k}: {v}" for k, v in launcher.envs.items())
    p = CleanParser(prog=launcher.prog, description="Run PETS (probabilistic ensembles with "
                    "trajectory sampling) and write trials.csv, config.json and learning_curve.png.")
    for name in _FLAGS:
        add_flag(p, name)
        if name == "--preset":
            p.add_argument("--env", default=launcher.default_env, choices=tuple(launcher.envs),
                           help=f"task variant ({env_help}) (default: %(default)s)")
    return p

