"""One launcher command line resolved into every setting of its run, checked before it starts.

:func:`resolve` is what every command goes through: the launchers, and compare and sweep for
each run they plan (so a bad combination fails before the first run, not after the others).
"""
from __future__ import annotations

import argparse
import copy
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from functools import cached_property
from pathlib import Path
from typing import Any

from pets_torch.mpc import PlannerConfig
from pets_torch.tasks import make_task
from pets_torch.tasks.task import Task
from pets_torch.value import ValueConfig
from runs.argtypes import fail
from runs.launch.flags import LauncherFlags, parse_flags, read_command_line
from runs.launch.launchers import Launcher, prog_for
from runs.launch.models import model_entry
from runs.launch.overrides import PLANNER_PATHS, override_planner
from runs.launch.presets import Preset, get_preset, on_device
from runs.launch.run_names import run_name
from runs.rundir import ARGV, CONFIG, jsonable, read_argv, read_config
from runs.rundir.config import from_saved
from runs.rundir.differences import distinct_name
from runs.rundir.errors import RunFileError


@dataclass(frozen=True)
class RunSettings:
    """Everything one launcher run uses, resolved and checked."""

    launcher: Launcher
    """The command line the run was given to (its ``prog`` names it in errors)."""
    task: Task
    """The task, with ``--episode-length`` applied."""
    model: str
    """The dynamics model's name in :data:`runs.launch.models.MODELS`."""
    preset_name: str
    """``fast`` or ``paper``."""
    preset: Preset
    """The preset with every command-line override applied."""
    seed: int
    """The one seed of every random stream."""
    device: str
    """torch device of model and planner."""
    threads: int | None
    """torch CPU threads: ``--threads`` or the model's default; None keeps torch's (all cores)."""
    eval_every: int
    """Evaluation episode every this many trials; 0 never."""
    out: Path
    """Parent of a fresh run directory."""
    progress: bool
    """Whether to show the progress bar."""
    argv: tuple[str, ...]
    """The command line as given (``argv.json``); for a resumed run, the one it was started with."""
    resume: Path | None = None
    """The run directory to continue, or None for a fresh run."""
    record_video: int = 0
    """Render every this many trials' episode to an MP4 in the run directory; 0 never."""
    tensorboard: bool = True
    """Write TensorBoard scalars into the run directory."""
    dtype_fallback: bool = False
    """``--dtype auto`` planned in float32 where the preset asks for bfloat16, because the
    device has no bfloat16 matmuls in hardware (:func:`pets_torch.precision.planning_dtype`)."""
    one_core: bool = False
    """``--threads 1`` given for a model that computes with JAX: its XLA work stays on one
    thread too (:meth:`runs.launch.models.ModelEntry.one_xla_thread`); the model's default
    thread count leaves XLA's pool as it is."""
    preset_before: Preset | None = None
    """The task's preset before the command line's overrides; the run's name tags each setting
    in which the run differs from it (:attr:`run_name`). None: the name tags nothing."""
    episode_length_before: int | None = None
    """The task's episode length before ``--episode-length``."""

    # The derived values below are computed once per settings object (a frozen dataclass keeps
    # them in its __dict__; ``replace`` makes a new object that computes its own), so that the
    # runner, once it has them, does not go back to the presets between run-directory steps.

    @cached_property
    def model_config(self) -> Any:
        """The model's config from the preset."""
        return self.preset.model_config(self.model)

    @cached_property
    def run_name(self) -> str:
        """The run directory's name (:func:`runs.launch.run_names.run_name`), with a tag before the
        seed for every setting the command line changed from the preset
        (:func:`runs.rundir.differences.distinct_name`, as a record's name has them):
        ``cartpole-ensemble-tsinf-icem-fast-pop20-h5-len10-s0``. The device, the trial count
        and the planning dtype, which ``--dtype auto`` picks by machine, are not tagged."""
        planner = self.preset.planner
        name = run_name(self.task.name, self.model, planner.propagation, planner.cem.optimizer,
                        planner.epistemic_bonus, self.preset_name, self.seed,
                        value=planner.terminal_value is not None)
        plain = self._named_only()
        if plain is None:
            return name
        return distinct_name(name, _untagged(self.config()), _untagged(plain.config()))

    def _named_only(self) -> RunSettings | None:
        """These settings with only what :func:`runs.launch.run_names.run_name` says kept from the
        command line (optimiser, propagation, bonus, terminal value), every other setting at
        :attr:`preset_before`'s value; None where that preset is unknown."""
        base = self.preset_before
        if base is None:
            return None
        mine = self.preset.planner
        value = (None if mine.terminal_value is None
                 else base.planner.terminal_value or ValueConfig())
        planner = replace(base.planner, cem=base.optimizer(mine.cem.optimizer),
                          propagation=mine.propagation, epistemic_bonus=mine.epistemic_bonus,
                          terminal_value=value)
        length = self.episode_length_before or self.task.episode_length
        return replace(self, preset=replace(base, planner=planner), eval_every=0,
                       task=replace(self.task, episode_length=length))

    def config(self) -> dict[str, Any]:
        """Every resolved setting that shapes the results: what ``config.json`` holds, as JSON
        reads it back (lists, not tuples), so it compares equal to a saved one. A copy: the
        caller may change it."""
        return copy.deepcopy(self._config)

    @cached_property
    def _config(self) -> dict[str, Any]:
        settings = {
            "task": self.task.name, "env_id": self.task.env_id, "model": self.model,
            "preset": self.preset_name, "seed": self.seed, "device": self.device,
            "episode_length": self.task.episode_length, "trials": self.preset.trials,
            "eval_every": self.eval_every, "planner": self.preset.planner,
            "model_config": self.model_config,
        }
        return json.loads(json.dumps(jsonable(settings)))


def _untagged(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` without what a run's name does not tag: its device, its trial count (which
    ``--resume --trials N`` changes afterwards) and its planning dtype."""
    model = {k: v for k, v in config.get("model_config", {}).items() if k != "planning_dtype"}
    return {**{k: v for k, v in config.items() if k not in ("device", "trials")},
            "model_config": model}


def resolve_preset(args: LauncherFlags, preset: Preset) -> Preset:
    """Apply command-line overrides to a preset."""
    # no --optimizer keeps the planner's (which is the preset's optimiser of its name)
    planned = override_planner(preset.planner, preset, {
        key: getattr(args, key) for key in ("optimizer", *PLANNER_PATHS)
        if hasattr(args, key)})  # the launchers have no --iterations
    planner = replace(planned, epistemic_bonus=args.epistemic_bonus, bonus_kind=_bonus_kind(args),
                      terminal_value=_terminal_value(args, preset.planner.terminal_value),
                      **_index_spread(args, planned.propagation))
    given = {"epochs": args.epochs, "max_train_steps": args.max_train_steps,
             "index_dim": args.index_dim, "prior_scale": args.prior_scale,
             "epinet_hidden": args.epinet_hidden, "num_bases": args.bases}
    given = {k: v for k, v in given.items() if v is not None}
    if given.get("max_train_steps") == 0:  # --max-train-steps 0: no cap
        given["max_train_steps"] = None
    preset = preset.map_models(lambda config: _with_fields(config, given))
    if args.dtype == "auto":
        preset = on_device(preset, args.device)
    else:
        preset = preset.map_models(lambda config: replace(config, planning_dtype=args.dtype))
    # the preset's own optimisers stay on it, so that a variant of the run (runs.evaluate's
    # optimizer=cem from an iCEM run) gets the preset's CEM, not the chosen one renamed
    return replace(preset, planner=planner, trials=args.trials or preset.trials,
                   cem=preset.optimizer("cem"), icem=preset.optimizer("icem"))


def _bonus_kind(args: LauncherFlags) -> str | None:
    """``--bonus-kind`` as the planner holds it: None for the default, the epistemic JSD."""
    if args.bonus_kind is None:
        return None
    if not args.epistemic_bonus:
        raise ValueError(f"--bonus-kind {args.bonus_kind} needs --epistemic-bonus BETA != 0 "
                         "(without a bonus there is nothing for it to measure)")
    return None if args.bonus_kind == "epistemic" else args.bonus_kind


def _index_spread(args: LauncherFlags, propagation: str) -> dict[str, Any]:
    """The planner's ``index_spread_weight`` and ``index_spread_in`` from ``--index-spread-weight``
    and ``--index-spread-in``; a combination that cannot plan is refused in the flags' words."""
    weight = args.index_spread_weight
    if weight and propagation != "tsinf":
        raise ValueError(f"--index-spread-weight {weight:g} needs --propagation tsinf (got "
                         f"{propagation}): only TS-infinity keeps each particle's index for a plan")
    if args.index_spread_in and args.index_spread_in != "all" and not weight:
        raise ValueError(f"--index-spread-in {args.index_spread_in} needs --index-spread-weight "
                         "KAPPA != 0")
    if args.index_spread_in == "eval":
        if not args.eval_every:
            raise ValueError("--index-spread-in eval needs --eval-every N (without evaluation "
                             "episodes nothing plans with the spread)")
    return {"index_spread_weight": weight, "index_spread_in": args.index_spread_in or "all"}


def _terminal_value(args: LauncherFlags, preset: ValueConfig | None) -> ValueConfig | None:
    """The terminal value ``--terminal-value``, ``--value-discount`` and ``--value-lambda`` ask
    for (over the preset's, if it has one); a value setting without a value is refused."""
    flags = {"discount": "--value-discount", "lam": "--value-lambda"}
    given: dict[str, float] = {k: v for k, v in (("discount", args.value_discount),
                                                  ("lam", args.value_lambda)) if v is not None}
    if not args.terminal_value and preset is None:
        if given:
            name = next(iter(given))
            raise ValueError(f"{flags[name]} {given[name]:g} needs --terminal-value "
                             "(the planner has no terminal value to discount)")
        return None
    if given.get("discount", 0.5) > 1.0:
        raise ValueError(f"--value-discount {given['discount']:g} is not in (0, 1]")
    if given.get("lam", 0.0) > 1.0:
        raise ValueError(f"--value-lambda {given['lam']:g} is not in [0, 1]")
    base = preset or ValueConfig()
    return replace(base, discount=given.get("discount", base.discount),
                   lam=given.get("lam", base.lam))


def _with_fields(config: Any, values: dict[str, Any]) -> Any:
    """``config`` with those of ``values`` that it has as fields: ``--epochs`` sets every
    model's epochs, ``--index-dim`` only those of the models that have an index."""
    names = {f.name for f in fields(config)}
    return replace(config, **{k: v for k, v in values.items() if k in names})


def resolve_task_and_preset(args: LauncherFlags,
                            base: tuple[Task, Preset] | None = None) -> tuple[Task, Preset]:
    """The task and preset a parsed command line asks for, overrides applied; ``base`` gives
    them before the overrides instead of ``--env`` and ``--preset`` (a custom env's)."""
    task, preset = base if base is not None else (make_task(args.env),
                                                  get_preset(args.env, args.preset))
    if args.episode_length is not None:
        task = replace(task, episode_length=args.episode_length)
    return task, resolve_preset(args, preset)


def from_args(launcher: Launcher, args: LauncherFlags, argv: Sequence[str],
              base: tuple[Task, Preset] | None = None) -> RunSettings:
    """The settings of a parsed fresh-run command line ``argv``; ValueError (one line) when
    they cannot run: a bad combination of flags, or no CUDA for ``--device cuda``. ``base``:
    the task and preset before overrides (:func:`resolve_task_and_preset`)."""
    if args.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise ValueError("--device cuda: no CUDA device is available here; use --device cpu")
    before = base if base is not None else (make_task(args.env), get_preset(args.env, args.preset))
    task, preset = resolve_task_and_preset(args, before)
    config, asked = preset.model_config(args.model), before[1].model_config(args.model)
    entry = model_entry(args.model)
    entry.check(config, preset.planner)
    threads = entry.threads(args.threads)
    fallback = args.dtype == "auto" and asked.planning_dtype != config.planning_dtype
    return RunSettings(launcher=launcher, task=task, model=args.model, preset_name=args.preset,
                       preset=preset, seed=args.seed, device=args.device, threads=threads,
                       eval_every=args.eval_every, out=args.out, progress=not args.no_progress,
                       argv=tuple(argv), record_video=args.record_video,
                       tensorboard=not args.no_tensorboard, dtype_fallback=fallback,
                       one_core=entry.one_xla_thread(args.threads), preset_before=before[1],
                       episode_length_before=before[0].episode_length)


def first_difference(saved: Any, today: Any, key: str = "") -> str | None:
    """The dotted key of the first setting that differs between two ``config.json`` contents
    (in ``today``'s order, then keys only ``saved`` has), or None when they are equal."""
    if isinstance(saved, dict) and isinstance(today, dict):
        for k in [*today, *(k for k in saved if k not in today)]:
            found = first_difference(saved.get(k), today.get(k), f"{key}.{k}" if key else k)
            if found is not None:
                return found
        return None
    return None if saved == today else key


def _lookup(config: dict[str, Any], key: str) -> Any:
    value: Any = config
    for part in key.split("."):
        value = value.get(part) if isinstance(value, dict) else None
    return value


def without_flag(argv: Sequence[str], flag: str) -> list[str]:
    """``argv`` without its ``flag VALUE`` (or ``flag=VALUE``)."""
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg == flag:
            skip = True
        elif not arg.startswith(f"{flag}="):
            out.append(arg)
    return out


def _resumed(launcher: Launcher, parser: argparse.ArgumentParser,
             args: LauncherFlags) -> RunSettings:
    """The settings of ``--resume RUN_DIR``: what shapes its results read from its
    ``config.json`` (the planner, the model's config, the task's episode length, the trial
    count, the evaluation interval), so that a preset changed since cannot continue the run
    under other settings than its finished trials had; its ``argv.json`` is the record of what
    was typed, read for what ``config.json`` does not hold (the threads, the custom env's
    functions, the logs). ``--trials N`` is one flag taken beside it: the run goes on to N
    trials (the trial count only ends the loop, so the trials are those of a run started with
    N), and its ``argv.json`` and ``config.json`` say N once it goes on
    (:func:`runs.launch.runner.run`). ``--dtype D`` (not auto) is the other: the trials after
    the resume plan in D, for a run moved to a CPU that would emulate its dtype many times
    slower; ``code.json`` notes from which trial on. A run directory without ``checkpoint.pt``
    yet (killed before trial 0 ended) is resumed too: it starts over there."""
    run_dir = args.resume
    assert run_dir is not None  # only called for --resume
    paths = [run_dir / ARGV, run_dir / CONFIG]
    if not all(p.is_file() for p in paths):
        raise ValueError(f"--resume {run_dir}: not a run directory with {ARGV} and {CONFIG}")
    saved = read_config(paths[1])
    _check_owner(launcher, run_dir, saved.get("task"))
    saved_argv = read_argv(paths[0])  # read as data: a run directory may come from anyone
    saved_args = parse_flags(parser, saved_argv, _flags_class(launcher))
    if saved_args.resume is not None:
        raise ValueError(f"--resume {run_dir}: its {ARGV} is itself a --resume")
    dtype = args.dtype if args.dtype != "auto" else _lookup(saved, "model_config.planning_dtype")
    if args.dtype != "auto":
        saved_argv = [*without_flag(saved_argv, "--dtype"), "--dtype", args.dtype]
    # the flags' own checks and the launcher's (a custom env's functions) run as for a fresh
    # start; what they resolve to today is then replaced by what the run ran with
    saved_args = replace(saved_args, dtype=dtype or "float32")
    if args.trials is not None:
        saved_args = replace(saved_args, trials=args.trials)
        saved_argv = [*without_flag(saved_argv, "--trials"), "--trials", str(args.trials)]
    settings = (launcher.settings or from_args)(launcher, saved_args, saved_argv)
    settings = with_saved_config(settings, saved, run_dir)
    if args.trials is not None:
        settings = replace(settings, preset=replace(settings.preset, trials=args.trials))
    if dtype is not None:
        settings = replace(settings, preset=settings.preset.map_models(
            lambda config: replace(config, planning_dtype=dtype)))
    return replace(settings, resume=run_dir, progress=settings.progress and not args.no_progress)


def with_saved_config(settings: RunSettings, saved: dict[str, Any], run_dir: Path) -> RunSettings:
    """``settings`` with every setting that shapes a run's results as ``saved`` (a run's
    ``config.json``, upgraded) holds it: the planner and the model's config rebuilt from it
    (:func:`runs.rundir.config.from_saved`), its trial count, evaluation interval and episode
    length. ValueError (one line) for a file this version cannot rebuild. A note names the
    first setting in which today's presets would differ."""
    model_type = type(settings.model_config)
    try:
        planner = from_saved(PlannerConfig, saved.get("planner"), "planner")
        model_config = from_saved(model_type, saved.get("model_config"), "model_config")
    except (RunFileError, TypeError, ValueError) as err:
        raise ValueError(f"--resume {run_dir}: {err}") from None
    for key in ("trials", "eval_every", "episode_length"):
        if type(saved.get(key)) is not int:
            raise ValueError(f"--resume {run_dir}: its {CONFIG} has no {key} (not a run's)")
    field = settings.preset.model_field(settings.model)
    preset = replace(settings.preset, planner=planner, trials=saved["trials"],
                     **{field: model_config})
    resumed = replace(settings, preset=preset, eval_every=saved["eval_every"],
                      task=replace(settings.task, episode_length=saved["episode_length"]))
    differs = first_difference(_untagged(saved), _untagged(settings.config()))
    if differs is not None:
        today = json.dumps(_lookup(settings.config(), differs))
        print(f"note: --resume {run_dir}: today's presets give another '{differs}' (saved "
              f"{json.dumps(_lookup(saved, differs))}, today {today}"
              f"); the run goes on with its {CONFIG}", file=sys.stderr)
    return resumed


def _check_owner(launcher: Launcher, run_dir: Path, task: Any) -> None:
    """ValueError naming the right command when ``--resume`` gives ``launcher`` a run of a task
    it does not run: resolving the run's saved flags would only fail this launcher's parser or
    report a setting that differs. A config without a task is left to the checks after."""
    if not isinstance(task, str):
        return
    try:
        owner = prog_for(task)
    except ValueError as err:
        raise ValueError(f"--resume {run_dir}: {err}") from None
    if owner != launcher.prog:
        raise ValueError(f"--resume {run_dir}: a run of {task}, which {launcher.prog} does not "
                         f"run; continue it with {owner} --resume {run_dir}")


def resolve(launcher: Launcher, argv: Sequence[str] | None = None, *,
            raising: bool = False) -> RunSettings:
    """Parse and check a launcher command line (``sys.argv[1:]`` when None). Anything wrong
    exits with one line on stderr and code 2, before the run starts; with ``raising``, it is a
    ValueError of that line instead, for a tool that rebuilds a run from its directory and
    says the error as its own (``runs.evaluate``, ``runs.video``)."""
    given = list(sys.argv[1:] if argv is None else argv)
    parser, args = read_command_line(launcher, given, raising)
    try:
        settings = (_resumed(launcher, parser, args) if args.resume is not None
                    else (launcher.settings or from_args)(launcher, args, given))
    except ValueError as err:  # configs validate themselves; report as a CLI error
        if raising:
            raise
        fail(parser.prog, str(err))
    # computed now, so that the runner has every setting before it writes the run directory
    settings.model_config, settings.run_name, settings._config  # noqa: B018
    return settings


def _flags_class(launcher: Launcher) -> type[LauncherFlags]:
    """The dataclass ``launcher``'s command line parses into."""
    return launcher.flags or LauncherFlags
