"""The launchers' flags, defined once: their types, choices and help.

``python -m runs.<family>`` takes all of them (:func:`launcher_parser`); the tools that drive
the launchers (compare, reproduce) add the ones they pass on with :func:`add_flag`, so a value
is checked by the same type wherever it is typed.
"""
from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pets_torch.mpc import PROPAGATIONS, SPREAD_EPISODES
from pets_torch.optimizers import OPTIMIZERS
from pets_torch.precision import DTYPES
from pets_torch.tasks import TASKS
from pets_torch.uncertainty import BONUS_KINDS
from pets_torch.value import ValueConfig
from runs.argtypes import (
    CleanParser,
    finite_float,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
    widths,
)
from runs.launch.launchers import Launcher
from runs.launch.models import MODELS
from runs.launch.presets import PRESET_NAMES, Preset, get_preset


def model_name(text: str) -> str:
    """An argparse type: a registered model (:data:`runs.launch.models.MODELS`)."""
    if text not in MODELS:
        raise argparse.ArgumentTypeError(f"model '{text}' is not one of {', '.join(MODELS)}")
    return text


def _shown(value: Any) -> str:
    """A preset value as the command line writes it: ``none``, ``0.1``, ``50,50``."""
    if value is None:
        return "none"
    if isinstance(value, tuple):
        return ",".join(_shown(v) for v in value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def _listed(names: list[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    return " and ".join(filter(None, [", ".join(names[:-1]), names[-1]]))


def preset_values(value: Callable[[Preset], Any]) -> str:
    """What the presets of every task set ``value(preset)`` to, for a ``--help`` default read
    from the presets themselves: ``2`` where all agree, else per preset name its most common
    value with the tasks that differ, ``fast 1 (mountain_car 5); paper 1``."""
    parts: list[str] = []
    everywhere: set[str] = set()
    for name in PRESET_NAMES:
        tasks: dict[str, list[str]] = {}
        for task in TASKS:
            tasks.setdefault(_shown(value(get_preset(task, name))), []).append(task)
        common = max(tasks, key=lambda v: len(tasks[v]))  # the first of equals: TASKS' order
        others = ", ".join(f"{_listed(t)} {v}" for v, t in tasks.items() if v != common)
        parts.append(f"{name} {common}" + (f" ({others})" if others else ""))
        everywhere |= tasks.keys()
    return next(iter(everywhere)) if len(everywhere) == 1 else "; ".join(parts)


def _model_field(field: str) -> Callable[[Preset], Any]:
    """``preset``'s ``field`` of every model config that has it, one value where they agree."""
    def value(preset: Preset) -> Any:
        configs = {m: preset.model_config(m) for m in MODELS}
        given = {m: getattr(c, field) for m, c in configs.items() if hasattr(c, field)}
        if len({_shown(v) for v in given.values()}) == 1:
            return next(iter(given.values()))
        return " ".join(f"{m}:{_shown(v)}" for m, v in given.items())
    return value


_FLAGS: dict[str, dict[str, Any]] = {
    "--model": dict(
        default="ensemble", choices=tuple(MODELS),
        help="dynamics model: " + "; ".join(f"{k} = {e.summary}" for k, e in MODELS.items())
        + " (default: %(default)s)"),
    "--propagation": dict(
        default=None, choices=PROPAGATIONS,
        help="trajectory sampling: ts1 redraws each particle's epistemic index every step, "
        "tsinf keeps it for the whole plan, expectation propagates the mean over indices "
        f"(default: the preset's, {preset_values(lambda p: p.planner.propagation)})"),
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
        default=None, choices=OPTIMIZERS,
        help="action-sequence optimiser: cem = the PETS paper's cross-entropy method; "
        "icem = iCEM (Pinneri et al. 2020: coloured-noise samples, a population that "
        "shrinks each iteration, elites kept into the next iteration and the next "
        "step), with the preset's iCEM settings (default: the preset's, "
        f"{preset_values(lambda p: p.default_optimizer)})"),
    "--noise-beta": dict(
        type=nonnegative_float, default=None, metavar="BETA",
        help="iCEM's noise exponent: candidates' power spectrum ~ 1/f^BETA along the horizon, "
        "0 = white noise; needs iCEM (default: the preset's iCEM, "
        f"{preset_values(lambda p: p.optimizer('icem').noise_beta)})"),
    "--init-std-scale": dict(
        type=positive_float, default=None, metavar="S",
        help="scale of the std each plan's sampling starts from, 1 = PETS's (high - low) / 4 "
        f"(default: the preset's, CEM {preset_values(lambda p: p.optimizer('cem').init_std_scale)}"
        f"; iCEM {preset_values(lambda p: p.optimizer('icem').init_std_scale)})"),
    "--population": dict(
        type=positive_int, default=None,
        help="CEM candidates per iteration, of which the optimiser's elite fraction "
        f"({preset_values(lambda p: p.planner.cem.elite_fraction)}) are its elites "
        "(default: the preset's)"),
    "--particles": dict(
        type=positive_int, default=None,
        help="particles per candidate, a multiple of the ensemble size (default: the preset's)"),
    "--horizon": dict(
        type=positive_int, default=None, help="planning horizon in steps (default: the preset's)"),
    "--replan-every": dict(
        type=positive_int, default=None, metavar="K",
        help="run CEM every K steps and execute K actions of each plan (default: the "
        f"preset's: {preset_values(lambda p: p.planner.replan_every)})"),
    "--epochs": dict(
        type=positive_int, default=None,
        help="model training epochs per trial (default: the preset's)"),
    "--max-train-steps": dict(
        type=nonnegative_int, default=None, metavar="N",
        help="cap each trial's model training at N gradient steps per member, so "
        "training stops growing with the data; 0 for no cap (default: the preset's: "
        f"{preset_values(_model_field('max_train_steps'))})"),
    "--epistemic-bonus": dict(
        type=finite_float, default=0.0, metavar="BETA",
        help="add BETA * epistemic uncertainty (JSD over the model's indices) to the "
        "planning reward at every step of every particle; > 0 explores, < 0 is "
        "risk-averse (default: %(default)s, plain PETS)"),
    "--bonus-kind": dict(
        default=None, choices=BONUS_KINDS,
        help="what --epistemic-bonus BETA multiplies: epistemic = the JSD of the model's "
        "indices, which shrinks with data; variance = the total predictive variance, "
        "aleatoric plus epistemic (prediction-error curiosity, drawn to irreducible noise); "
        "needs --epistemic-bonus (default: epistemic)"),
    "--terminal-value": dict(
        action="store_true",
        help="add gamma^H V(s_H) at the end of every plan's horizon, V fitted before each "
        "trial to TD(lambda) returns of all real transitions (LOOP, TD-MPC), so that a reward "
        "beyond the horizon steers the plan; evaluation episodes keep it (default: off)"),
    "--value-discount": dict(
        type=positive_float, default=None, metavar="GAMMA",
        help="the terminal value's discount gamma, in (0, 1]; needs --terminal-value "
        f"(default: {ValueConfig.discount:g})"),
    "--value-lambda": dict(
        type=nonnegative_float, default=None, metavar="LAMBDA",
        help="lambda of the terminal value's TD(lambda) targets, in [0, 1]: 1 = the "
        "discounted real return, 0 = the one-step bootstrap; needs --terminal-value "
        f"(default: {ValueConfig.lam:g})"),
    "--index-spread-weight": dict(
        type=finite_float, default=0.0, metavar="KAPPA",
        help="score each plan by the mean over the model's epistemic indices of their "
        "particles' mean return plus KAPPA times the std over the indices: < 0 is "
        "pessimistic (risk-averse), > 0 optimistic (an upper confidence bound); needs "
        "tsinf propagation (default: %(default)s, the mean over particles as PETS)"),
    "--index-spread-in": dict(
        default=None, choices=SPREAD_EPISODES,
        help="which episodes plan with --index-spread-weight: all, or eval (only the "
        "--eval-every evaluation episodes; training plans as PETS) (default: all)"),
    "--eval-every": dict(
        type=nonnegative_int, default=0, metavar="N",
        help="every N trials also run an evaluation episode planned without the bonus, "
        "logged as eval_return and not added to the data (default: %(default)s, never)"),
    "--index-dim": dict(
        type=positive_int, default=None,
        help="epinet: dimension d of the epistemic index z ~ N(0, I_d) (default: the "
        f"preset's, {preset_values(_model_field('index_dim'))})"),
    "--prior-scale": dict(
        type=nonnegative_float, default=None,
        help="epinet: scale of the fixed random prior network; sets the epistemic spread "
        "away from the data (default: the preset's, recorded in config.json: "
        f"{preset_values(_model_field('prior_scale'))})"),
    "--epinet-hidden": dict(
        type=widths, default=None,
        help="epinet: comma-separated hidden widths of the epinet and its prior (default: the "
        f"preset's: {preset_values(_model_field('epinet_hidden'))})"),
    "--bases": dict(
        type=positive_int, default=None, metavar="B",
        help="epinet: independent epinets, each its own base network, epinet and prior, "
        "mixed as an ensemble (costs B times one; default: the preset's, "
        f"{preset_values(_model_field('num_bases'))})"),
    "--episode-length": dict(
        type=positive_int, default=None,
        help="override the task's episode length (for quick tries)"),
    "--dtype": dict(
        default="auto", choices=("auto", *DTYPES),
        help="dtype of the models' matmuls when planning (training stays float32): auto = the "
        f"preset's ({preset_values(_model_field('planning_dtype'))}), but float32 for "
        "bfloat16 on a device that does not multiply bfloat16 in hardware (AMX, AVX512-BF16 or "
        "a CUDA GPU), where torch emulates it many times slower (default: %(default)s)"),
    "--threads": dict(
        type=positive_int, default=None,
        help="CPU threads for torch (default: each model's: "
        + ", ".join(f"{e.default_threads or 'all cores'} for the {k}" for k, e in MODELS.items())
        + "; the epinet's torch side is only small elementwise work, whose spinning OpenMP "
        "threads would otherwise steal the cores from XLA's pool); 1 also keeps an epinet "
        "run's XLA work on one thread, unless XLA_FLAGS says otherwise"),
    "--resume": dict(
        type=Path, default=None, metavar="RUN_DIR",
        help="continue a killed run from its last finished trial, with its own saved "
        "flags (other flags are ignored, but --trials N, which continues it, finished or not, "
        "to N trials, and --dtype D, which plans its later trials in D on a CPU that would "
        "emulate its own dtype); same results as an uninterrupted run on CPU. Refused when "
        "those flags resolve to other settings today than its config.json"),
    "--record-video": dict(
        type=nonnegative_int, default=0, metavar="N",
        help="render the episode of every N-th trial (N, 2N, ...) with MuJoCo's offscreen "
        "renderer to RUN_DIR/video_trialTTT.mp4; needs EGL or OSMesa, else one line says "
        "what to install and the run goes on without (default: %(default)s, off)"),
    "--no-tensorboard": dict(
        action="store_true",
        help="do not write TensorBoard scalars to RUN_DIR/tensorboard (shown by "
        "tensorboard --logdir results)"),
    "--no-progress": dict(action="store_true", help="hide the progress bar"),
}
"""Every launcher flag but ``--env`` (whose choices are the launcher's) with its
``add_argument`` keywords, in ``--help`` order."""


def flag_keywords() -> dict[str, dict[str, Any]]:
    """Every launcher flag but ``--env`` with a copy of its ``add_argument`` keywords, in
    ``--help`` order: for the tools that pass the launchers' flags on (compare, sweep)."""
    return {name: dict(keywords) for name, keywords in _FLAGS.items()}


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

