"""``python -m runs.evaluate RUN_DIR``: a run's trained model replanned with other planner sizes.

Plays ``--episodes`` episodes from resets seeded ``--seed``, ``--seed + 1``, ... with the model
of the run's checkpoint: once with the run's own planner and once per ``--planner`` variant.
The episodes of every planner start from the same states (the same goals), so the returns say
how much a larger population, more particles or a longer horizon would gain with the model as
it is: what the planner costs, as against what the model costs. ``members=M`` plans an
ensemble run's model with its first ``M`` members only: what the members' disagreement is worth
to the planner.

``--trial K`` plans with trial K's model, made again by replaying the run's fits up to that
trial; ``--data OTHER_RUN`` replays the same fits (the run's configuration, initialisation and
training stream) on another run's transitions, trial by trial: the same model trained on other
data, so that what a model is worth can be told from what the data its run collected are
worth.
"""
from __future__ import annotations

import json
import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import torch

from pets_torch.buffer import ReplayBuffer
from pets_torch.cem import OPTIMIZERS
from pets_torch.dynamics import DynamicsModel
from pets_torch.ensemble import ProbabilisticEnsemble
from pets_torch.loop import run_episode
from pets_torch.mpc import PROPAGATIONS, MPCPlanner, PlannerConfig
from runs.argtypes import (
    ToolParser,
    command,
    nonnegative_int,
    positive_int,
    write_out,
)
from runs.inspect.run_model import add_model_flags, load_run_model, load_run_value, use_run_threads
from runs.launch.models import model_entry
from runs.launch.overrides import override_planner
from runs.launch.presets import Preset
from runs.rundir.names import CHECKPOINT

PLANNER_KEYS = ("optimizer", "population", "particles", "horizon", "iterations", "noise_beta",
                "init_std_scale", "propagation", "kappa", "bonus")
"""What a ``--planner`` variant may set. ``optimizer`` (``cem`` or ``icem``) takes the run's
preset's optimiser of that name and is applied first; the elites keep the optimiser's share
of the population (``elite_fraction``), as with the launchers' ``--population``;
``noise_beta`` is iCEM's noise exponent; ``init_std_scale`` the scale of the std each plan
starts from (1: PETS's);
``propagation`` is ``ts1``, ``tsinf`` or ``expectation`` (the mean over the members or
indices as one deterministic model: the planner without the model's spread); ``kappa`` the
index-spread weight of the plan score (``PlannerConfig.index_spread_weight``: < 0 pessimistic,
TS-infinity only) and ``bonus`` the per-step epistemic weight (``epistemic_bonus``: < 0
penalises the model's disagreement), both any finite number."""
VARIANT_KEYS = (*PLANNER_KEYS, "members")
"""What a ``--planner`` variant may set: the planner's keys and, for an ensemble run,
``members``, the number of its members the planner uses (the first ones)."""


@dataclass(frozen=True)
class Evaluation:
    """One planner's episodes."""

    label: str
    """``run`` for the run's own planner, else the variant as given."""
    planner: PlannerConfig
    members: int | None
    """Ensemble members planned with; ``None`` for an epinet run."""
    returns: tuple[float, ...]
    """Per episode, in reset-seed order."""
    ms_per_step: float
    """Mean planning time per step."""
    dtype: str = "float32"
    """The dtype of the model's matmuls when planning."""

    @property
    def mean(self) -> float:
        return statistics.mean(self.returns)


def _variant_values(text: str) -> dict[str, str]:
    """``key=value,...`` -> ``{key: value}``; ValueError naming an item that is not one."""
    values: dict[str, str] = {}
    for item in (t for t in text.split(",") if t):
        key, sep, value = item.partition("=")
        if key not in VARIANT_KEYS or not sep:
            raise ValueError(f"--planner '{text}': '{item}' is not key=value with key one of "
                             f"{', '.join(VARIANT_KEYS)}")
        values[key] = value
    return values


def _float_value(text: str, values: dict[str, str], key: str, positive: bool) -> float:
    """``values[key]`` as a finite float ``> 0`` (``positive``) or ``>= 0``; ValueError naming
    it otherwise."""
    try:
        value = float(values[key])
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and (value > 0 if positive else value >= 0)):
        raise ValueError(f"--planner '{text}': {key}={values[key]} is not a number "
                         f"{'> 0' if positive else '>= 0'}")
    return value


def planner_variant(base: PlannerConfig, text: str, preset: Preset) -> PlannerConfig:
    """``base`` with ``text``'s ``key=value,...`` (keys from :data:`PLANNER_KEYS`; ``members``
    is left to :func:`model_variant`); ValueError with one line naming the bad key or value."""
    values = _variant_values(text)
    if "optimizer" in values and values["optimizer"] not in OPTIMIZERS:
        raise ValueError(f"--planner '{text}': optimizer={values['optimizer']} is not one of "
                         f"{', '.join(OPTIMIZERS)}")
    sizes: dict[str, int] = {}
    for key in ("population", "particles", "horizon", "iterations"):
        if key in values:
            try:
                sizes[key] = int(values[key])
            except ValueError:
                raise ValueError(f"--planner '{text}': {key}={values[key]} is not an integer") from None
            if sizes[key] < 1:
                raise ValueError(f"--planner '{text}': {key}={values[key]} must be >= 1")
    if values.get("propagation", base.propagation) not in PROPAGATIONS:
        raise ValueError(f"--planner '{text}': propagation={values['propagation']} is not one of "
                         f"{', '.join(PROPAGATIONS)}")
    overrides = {
        "optimizer": values.get("optimizer"),
        "noise_beta": (_float_value(text, values, "noise_beta", positive=False)
                       if "noise_beta" in values else None),
        "init_std_scale": (_float_value(text, values, "init_std_scale", positive=True)
                           if "init_std_scale" in values else None),
        "propagation": values.get("propagation"), **sizes}
    kappa = _signed_value(text, values, "kappa") if "kappa" in values else None
    bonus = _signed_value(text, values, "bonus") if "bonus" in values else None
    try:
        planner = override_planner(base, preset, overrides, spell=_as_item)
        if kappa is None and bonus is None:
            return planner
        return replace(planner,
                       index_spread_weight=planner.index_spread_weight if kappa is None else kappa,
                       epistemic_bonus=planner.epistemic_bonus if bonus is None else bonus)
    except ValueError as err:
        raise ValueError(f"--planner '{text}': {err}") from None


def _signed_value(text: str, values: dict[str, str], key: str) -> float:
    """``values[key]`` as a finite float of either sign; ValueError naming it otherwise."""
    try:
        value = float(values[key])
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise ValueError(f"--planner '{text}': {key}={values[key]} is not a finite number")
    return value


def _as_item(key: str, value: object) -> str:
    """A ``--planner`` variant's spelling of one override (:data:`runs.launch.overrides.Spell`):
    ``noise_beta=1``."""
    return f"{key}={value:g}" if isinstance(value, float) else f"{key}={value}"


def model_variant(model: DynamicsModel, text: str) -> DynamicsModel:
    """``model``, or for ``members=M`` in ``text`` its first ``M`` members
    (:meth:`~pets_torch.ensemble.ProbabilisticEnsemble.subset`); ValueError with one line for a
    bad ``M`` or a model that is not an ensemble."""
    values = _variant_values(text)
    if "members" not in values:
        return model
    if not isinstance(model, ProbabilisticEnsemble):
        raise ValueError(f"--planner '{text}': members applies to ensemble runs only")
    try:
        members = int(values["members"])
    except ValueError:
        raise ValueError(f"--planner '{text}': members={values['members']} is not an integer") from None
    try:
        return model.subset(members)
    except ValueError as err:  # the range is subset's to check; the message names the flag
        raise ValueError(f"--planner '{text}': {err}") from None


def evaluate(run_dir: Path, variants: Sequence[str], episodes: int, seed: int,
             device: str | None = None, trial: int | None = None,
             data_dir: Path | None = None, dtype: str = "auto") -> list[Evaluation]:
    """The run's own planner and each variant, ``episodes`` episodes each from the same resets,
    with the checkpoint's model or the run's fits replayed (``trial``, ``data_dir``), planning
    in ``dtype`` (:func:`~runs.checkpoint.load_run_model`)."""
    settings, model = load_run_model(run_dir, trial, device, data_dir, dtype)
    task, device = settings.task, device or settings.device
    value = load_run_value(run_dir, settings, device, trial, data_dir)
    planners = [("run", settings.preset.planner, model)]
    for text in variants:
        planner = planner_variant(settings.preset.planner, text, settings.preset)
        variant_model: Any = model_variant(model, text)  # the model itself or an ensemble's subset
        if variant_model is model:
            model_entry(settings.model).check(settings.model_config, planner)
        elif planner.propagation != "expectation" and planner.num_particles % variant_model.num_members:
            raise ValueError(f"--planner '{text}': particles={planner.num_particles} must be a "
                             f"multiple of members={variant_model.num_members}")
        planners.append((text, planner, variant_model))
    env = task.make_env()
    results = []
    for label, config, model in planners:
        returns, times = [], []
        for i in range(episodes):
            # each episode's planning noise as its own, so a variant's episode i and the run's
            # start alike: the same reset, the same planning seed
            mpc = MPCPlanner(task, model, config, torch.Generator(device).manual_seed(seed + i),
                             device, value)
            env.reset(seed=seed + i)  # seeds the env's generator; run_episode's reset draws from it
            ret, step_s = run_episode(env, mpc.act, ReplayBuffer(task.obs_dim, task.act_dim),
                                      task.episode_length)
            returns.append(ret)
            times += step_s
        members = model.num_members if isinstance(model, ProbabilisticEnsemble) else None
        results.append(Evaluation(label, config, members, tuple(returns),
                                  1000 * statistics.mean(times), settings.model_config.planning_dtype))
    env.close()
    return results


def format_table(results: Sequence[Evaluation]) -> str:
    """Markdown: one row per planner, its sizes, the mean and each episode's return."""
    lines = ["| planner | optimizer | propagation | population | particles | horizon | iterations "
             "| members | kappa | bonus | dtype | ms / step | mean return | returns |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in results:
        c = r.planner
        lines.append(f"| {r.label} | {c.cem.optimizer} | {c.propagation} | {c.cem.population} | "
                     f"{c.num_particles} | {c.horizon} | "
                     f"{c.cem.iterations} | {'–' if r.members is None else r.members} | "
                     f"{c.index_spread_weight:g} | {c.epistemic_bonus:g} | {r.dtype} | "
                     f"{r.ms_per_step:.0f} | {r.mean:.1f} | "
                     + ", ".join(f"{x:.1f}" for x in r.returns) + " |")
    return "\n".join(lines)


def model_caption(run_dir: Path, trial: int | None = None, data_dir: Path | None = None) -> str:
    """The line above the table: which model planned, the checkpoint's or a refit one."""
    if data_dir is not None:
        upto = f"up to trial {trial}" if trial is not None else "through all its trials"
        return f"model: {run_dir}'s, refit on {data_dir}'s transitions {upto}"
    if trial is not None:
        return f"model: {run_dir}'s, its fits replayed up to trial {trial}"
    return f"model: {run_dir}'s checkpoint"


def build_parser() -> ToolParser:
    p = ToolParser(prog="python -m runs.evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                   help="a run directory (config.json, argv.json, trials.csv, checkpoint.pt)")
    p.add_argument("--planner", action="append", default=[], metavar="KEY=VALUE,...",
                   help=f"a planner variant to compare, keys from {', '.join(VARIANT_KEYS)}, "
                   "e.g. population=400,particles=20 or optimizer=icem,noise_beta=1, or "
                   "members=1 (an ensemble run's first member alone) or propagation=expectation (the "
                   "mean model, without its spread) or kappa=-1 (a pessimistic plan score over "
                   "the epistemic indices) or bonus=-1 (a penalty on their disagreement per "
                   "step); repeat for several")
    p.add_argument("--episodes", type=positive_int, default=3, help="per planner (default: 3)")
    p.add_argument("--seed", type=nonnegative_int, default=1000,
                   help="reset and planning seed of the first episode, then +1 per episode "
                   "(default: %(default)s, away from the run's own seeds)")
    p.add_argument("--trial", type=positive_int, default=None, metavar="K",
                   help="plan with trial K's model, the run's fits replayed up to trial K (on "
                   "--data's transitions if given), instead of the checkpoint's")
    p.add_argument("--data", type=Path, default=None, metavar="OTHER_RUN",
                   help="replay the run's fits (its configuration, initialisation and training "
                   "stream) on this run's transitions, a run of the same task")
    add_model_flags(p)
    p.add_out("--out", default=None,
              help="also write the results as JSON here")
    return p


def main(argv: Sequence[str] | None = None) -> list[Evaluation]:
    p = build_parser()
    args = p.parse_args(argv)
    if not (args.run_dir / CHECKPOINT).is_file():
        p.error(f"{args.run_dir}: no {CHECKPOINT} (not a run directory?)")
    use_run_threads(args.threads, args.run_dir)
    try:
        results = evaluate(args.run_dir, args.planner, args.episodes, args.seed,
                           trial=args.trial, data_dir=args.data, dtype=args.dtype)
    except ValueError as err:
        p.error(str(err))
    print(model_caption(args.run_dir, args.trial, args.data))
    print(format_table(results))
    if args.out is not None:
        write_out(p.prog, args.out, lambda: _write(args.out, args, results))
    return results


def _write(out: Path, args: Any, results: list[Evaluation]) -> None:
    """``--out``'s JSON: the command's settings and each planner's returns."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(
        {"run_dir": str(args.run_dir), "episodes": args.episodes, "seed": args.seed,
         "trial": args.trial, "data": None if args.data is None else str(args.data),
         "results": [{"planner": r.label, "optimizer": r.planner.cem.optimizer,
                      "propagation": r.planner.propagation, "population": r.planner.cem.population,
                      "particles": r.planner.num_particles, "horizon": r.planner.horizon,
                      "iterations": r.planner.cem.iterations, "members": r.members,
                      "kappa": r.planner.index_spread_weight,
                      "bonus": r.planner.epistemic_bonus,
                      "dtype": r.dtype, "ms_per_step": r.ms_per_step,
                      "returns": list(r.returns)} for r in results]}, indent=1) + "\n")


console = command(main)
"""The console script ``pets-evaluate``: :func:`main`, its return value kept from the exit status."""


if __name__ == "__main__":
    console()
