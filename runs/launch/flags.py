"""The launchers' command line, declared once as a dataclass: :class:`LauncherFlags`.

Each field is the flag ``--field-name``; its docstring is the flag's ``--help`` (``{name}``
filled from :data:`HELP_VALUES`, the presets' own values, and ``%(default)s`` by argparse) and
its metadata how argparse reads it (:func:`flag`). ``python -m runs.<family>`` takes all of
them (:func:`launcher_parser`, which parses into a :class:`LauncherFlags`); the tools that drive
the launchers (compare, sweep, reproduce) add the ones they pass on with :func:`add_flag`, so a
value is checked by the same type wherever it is typed. A flag given twice is refused: "the last
one wins" would let a typed value silently replace another.
"""
from __future__ import annotations

import argparse
import ast
import inspect
import json
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from functools import cache
from pathlib import Path
from typing import Any, NoReturn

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


def _model_field(name: str) -> Callable[[Preset], Any]:
    """``preset``'s ``name`` of every model config that has it, one value where they agree."""
    def value(preset: Preset) -> Any:
        configs = {m: preset.model_config(m) for m in MODELS}
        given = {m: getattr(c, name) for m, c in configs.items() if hasattr(c, name)}
        if len({_shown(v) for v in given.values()}) == 1:
            return next(iter(given.values()))
        return " ".join(f"{m}:{_shown(v)}" for m, v in given.items())
    return value


def _help_values() -> dict[str, str]:
    """The values the flags' help names by ``{key}``: the registered models and the presets'
    own settings, read from the registries."""
    return {
        "models": "; ".join(f"{k} = {e.summary}" for k, e in MODELS.items()),
        "propagation": preset_values(lambda p: p.planner.propagation),
        "optimizer": preset_values(lambda p: p.default_optimizer),
        "noise_beta": preset_values(lambda p: p.optimizer("icem").noise_beta),
        "cem_std": preset_values(lambda p: p.optimizer("cem").init_std_scale),
        "icem_std": preset_values(lambda p: p.optimizer("icem").init_std_scale),
        "elite_fraction": preset_values(lambda p: p.planner.cem.elite_fraction),
        "replan_every": preset_values(lambda p: p.planner.replan_every),
        "max_train_steps": preset_values(_model_field("max_train_steps")),
        "value_discount": f"{ValueConfig.discount:g}",
        "value_lambda": f"{ValueConfig.lam:g}",
        "index_dim": preset_values(_model_field("index_dim")),
        "prior_scale": preset_values(_model_field("prior_scale")),
        "epinet_hidden": preset_values(_model_field("epinet_hidden")),
        "bases": preset_values(_model_field("num_bases")),
        "planning_dtype": preset_values(_model_field("planning_dtype")),
        "threads": ", ".join(f"{e.default_threads or 'all cores'} for the {k}"
                             for k, e in MODELS.items()),
    }


HELP_VALUES: dict[str, str] = _help_values()
"""The help's ``{key}`` values, read once at import: a parser is then built from text alone."""


def flag(default: Any = None, *, type: Callable[[str], Any] | None = None,
         choices: Sequence[str] | None = None, metavar: str | None = None,
         switch: bool = False, launcher: bool = False, group: str | None = None) -> Any:
    """A :class:`LauncherFlags` field: its default and how argparse reads it (``type`` parses
    and checks the text, ``choices`` the allowed values, ``switch`` a flag without a value that
    sets True); ``launcher``: the launcher gives its choices, default and help (``--env``);
    ``group``: ``planner`` or ``training``, the mapping of :func:`runs.api.run` that sets it."""
    keywords: dict[str, Any] = {"action": "store_true"} if switch else {"default": default}
    keywords.update({k: v for k, v in (("type", type), ("choices", choices),
                                       ("metavar", metavar)) if v is not None})
    return field(default=False if switch else default,
                 metadata={"keywords": keywords, "launcher": launcher, "group": group})


@dataclass(frozen=True)
class LauncherFlags:
    """A task launcher's command line, parsed and typed; None keeps the preset's value. The
    fields' order is ``--help``'s."""

    model: str = flag("ensemble", choices=tuple(MODELS))
    """dynamics model: {models} (default: %(default)s)"""
    propagation: str | None = flag(choices=PROPAGATIONS, group="planner")
    """trajectory sampling: ts1 redraws each particle's epistemic index every step, tsinf
    keeps it for the whole plan, expectation propagates the mean over indices (default: the
    preset's, {propagation})"""
    trials: int | None = flag(type=positive_int)
    """MPC trials after the random-action rollout (default: the preset's)"""
    seed: int = flag(0, type=nonnegative_int)
    """one seed for env, model init, training and planning (default: %(default)s)"""
    preset: str = flag("fast", choices=PRESET_NAMES)
    """fast: tuned for a 2-core CPU; paper: the PETS paper's hyperparameters (GPU-sized)
    (default: %(default)s)"""
    env: str = flag("", launcher=True)
    """the task variant; its choices, default and help are the launcher's"""
    out: Path = flag(Path("results"), type=Path)
    """parent directory; each run makes a fresh subdirectory (default: %(default)s)"""
    device: str = flag("cpu", choices=("cpu", "cuda"))
    """torch device for model and planner (default: %(default)s)"""
    optimizer: str | None = flag(choices=OPTIMIZERS, group="planner")
    """action-sequence optimiser: cem = the PETS paper's cross-entropy method; icem = iCEM
    (Pinneri et al. 2020: coloured-noise samples, a population that shrinks each iteration,
    elites kept into the next iteration and the next step), with the preset's iCEM settings
    (default: the preset's, {optimizer})"""
    noise_beta: float | None = flag(type=nonnegative_float, metavar="BETA", group="planner")
    """iCEM's noise exponent: candidates' power spectrum ~ 1/f^BETA along the horizon, 0 =
    white noise; needs iCEM (default: the preset's iCEM, {noise_beta})"""
    init_std_scale: float | None = flag(type=positive_float, metavar="S", group="planner")
    """scale of the std each plan's sampling starts from, 1 = PETS's (high - low) / 4
    (default: the preset's, CEM {cem_std}; iCEM {icem_std})"""
    population: int | None = flag(type=positive_int, group="planner")
    """CEM candidates per iteration, of which the optimiser's elite fraction
    ({elite_fraction}) are its elites (default: the preset's)"""
    particles: int | None = flag(type=positive_int, group="planner")
    """particles per candidate, a multiple of the ensemble size (default: the preset's)"""
    horizon: int | None = flag(type=positive_int, group="planner")
    """planning horizon in steps (default: the preset's)"""
    replan_every: int | None = flag(type=positive_int, metavar="K", group="planner")
    """run CEM every K steps and execute K actions of each plan (default: the preset's:
    {replan_every})"""
    epochs: int | None = flag(type=positive_int, group="training")
    """model training epochs per trial (default: the preset's)"""
    max_train_steps: int | None = flag(type=nonnegative_int, metavar="N", group="training")
    """cap each trial's model training at N gradient steps per member, so training stops
    growing with the data; 0 for no cap (default: the preset's: {max_train_steps})"""
    epistemic_bonus: float = flag(0.0, type=finite_float, metavar="BETA", group="planner")
    """add BETA * epistemic uncertainty (JSD over the model's indices) to the planning reward
    at every step of every particle; > 0 explores, < 0 is risk-averse (default: %(default)s,
    plain PETS)"""
    bonus_kind: str | None = flag(choices=BONUS_KINDS)
    """what --epistemic-bonus BETA multiplies: epistemic = the JSD of the model's indices,
    which shrinks with data; variance = the total predictive variance, aleatoric plus
    epistemic (prediction-error curiosity, drawn to irreducible noise); needs
    --epistemic-bonus (default: epistemic)"""
    terminal_value: bool = flag(switch=True)
    """add gamma^H V(s_H) at the end of every plan's horizon, V fitted before each trial to
    TD(lambda) returns of all real transitions (LOOP, TD-MPC), so that a reward beyond the
    horizon steers the plan; evaluation episodes keep it (default: off)"""
    value_discount: float | None = flag(type=positive_float, metavar="GAMMA")
    """the terminal value's discount gamma, in (0, 1]; needs --terminal-value (default:
    {value_discount})"""
    value_lambda: float | None = flag(type=nonnegative_float, metavar="LAMBDA")
    """lambda of the terminal value's TD(lambda) targets, in [0, 1]: 1 = the discounted real
    return, 0 = the one-step bootstrap; needs --terminal-value (default: {value_lambda})"""
    index_spread_weight: float = flag(0.0, type=finite_float, metavar="KAPPA", group="planner")
    """score each plan by the mean over the model's epistemic indices of their particles'
    mean return plus KAPPA times the std over the indices: < 0 is pessimistic (risk-averse),
    > 0 optimistic (an upper confidence bound); needs tsinf propagation (default:
    %(default)s, the mean over particles as PETS)"""
    index_spread_in: str | None = flag(choices=SPREAD_EPISODES, group="planner")
    """which episodes plan with --index-spread-weight: all; train (the --eval-every evaluation
    episodes plan as PETS, as they plan without the bonus); or eval (only the evaluation
    episodes; training plans as PETS) (default: all)"""
    eval_every: int = flag(0, type=nonnegative_int, metavar="N")
    """every N trials also run an evaluation episode planned without the bonus, logged as
    eval_return and not added to the data (default: %(default)s, never)"""
    index_dim: int | None = flag(type=positive_int, group="training")
    """epinet: dimension d of the epistemic index z ~ N(0, I_d) (default: the preset's,
    {index_dim})"""
    prior_scale: float | None = flag(type=nonnegative_float, group="training")
    """epinet: scale of the fixed random prior network; sets the epistemic spread away from
    the data (default: the preset's, recorded in config.json: {prior_scale})"""
    epinet_hidden: tuple[int, ...] | None = flag(type=widths, group="training")
    """epinet: comma-separated hidden widths of the epinet and its prior (default: the
    preset's: {epinet_hidden})"""
    bases: int | None = flag(type=positive_int, metavar="B", group="training")
    """epinet: independent epinets, each its own base network, epinet and prior, mixed as an
    ensemble (costs B times one; default: the preset's, {bases})"""
    episode_length: int | None = flag(type=positive_int)
    """override the task's episode length (for quick tries)"""
    dtype: str = flag("auto", choices=("auto", *DTYPES))
    """dtype of the models' matmuls when planning (training stays float32): auto = the
    preset's ({planning_dtype}), but float32 for bfloat16 on a device that does not multiply
    bfloat16 in hardware (AMX, AVX512-BF16 or a CUDA GPU), where torch emulates it many times
    slower (default: %(default)s)"""
    threads: int | None = flag(type=positive_int)
    """CPU threads for torch (default: each model's: {threads}; the epinet's torch side is
    only small elementwise work, whose spinning OpenMP threads would otherwise steal the cores
    from XLA's pool); 1 also keeps an epinet run's XLA work on one thread, unless XLA_FLAGS
    says otherwise"""
    resume: Path | None = flag(type=Path, metavar="RUN_DIR")
    """continue a killed run from its last finished trial, with the settings of its
    config.json (other settings flags are ignored, but --trials N, which continues it,
    finished or not, to N trials, and --dtype D, which plans its later trials in D on a CPU
    that would emulate its own dtype); same results as an uninterrupted run on CPU"""
    record_video: int = flag(0, type=nonnegative_int, metavar="N")
    """render the episode of every N-th trial (N, 2N, ...) with MuJoCo's offscreen renderer
    to RUN_DIR/video_trialTTT.mp4; needs EGL or OSMesa, else one line says what to install
    and the run goes on without (default: %(default)s, off)"""
    no_tensorboard: bool = flag(switch=True)
    """do not write TensorBoard scalars to RUN_DIR/tensorboard (shown by tensorboard --logdir
    results)"""
    no_progress: bool = flag(switch=True)
    """hide the progress bar"""

    @classmethod
    def from_namespace(cls, args: argparse.Namespace) -> LauncherFlags:
        """The flags an argparse parse of :func:`launcher_parser` (or a parser with more flags,
        which a subclass declares) gives."""
        return cls(**{f.name: getattr(args, f.name) for f in fields(cls)})

    @classmethod
    def group(cls, name: str) -> tuple[str, ...]:
        """The fields of group ``name`` (:func:`flag`), in ``--help``'s order."""
        return tuple(f.name for f in fields(cls) if f.metadata.get("group") == name)

    def checked(self) -> LauncherFlags:
        """These flags, each value away from its default checked as its flag's text would be
        (``population=0`` is refused as ``--population 0`` is); ValueError naming the field,
        the value and what it may be. For flags built in Python, not parsed (:mod:`runs.api`)."""
        for f in fields(self):
            value, keywords = getattr(self, f.name), f.metadata["keywords"]
            if value == f.default or value is None or f.metadata["launcher"]:
                continue
            choices = keywords.get("choices")
            if choices is not None and value not in choices:
                raise ValueError(f"{f.name} {value!r} is not one of {', '.join(choices)}")
            parse = keywords.get("type")
            if parse is not None and parse is not Path:
                try:
                    parse(_as_text(value))
                except argparse.ArgumentTypeError as err:
                    raise ValueError(f"{f.name}: {err}") from None
        return self

    def argv(self) -> list[str]:
        """The command line that gives these flags: every flag away from its default, a
        subclass's own first (a custom env's), then in ``--help``'s order (``argv.json``'s
        record of a run the Python API started)."""
        out: list[str] = []
        own = [f for f in fields(self) if f.name not in LauncherFlags.__dataclass_fields__]
        for f in [*own, *(f for f in fields(self) if f not in own)]:
            value, keywords = getattr(self, f.name), f.metadata["keywords"]
            if value == f.default and not f.metadata["launcher"]:
                continue
            name = flag_name(f.name)
            out += [name] if keywords.get("action") == "store_true" else [name, _as_text(value)]
        return out


def _as_text(value: Any) -> str:
    """``value`` as a command line writes it, every digit kept: ``0.5``, ``50,50``, ``3``, a
    JSON object (``--env-kwargs``)."""
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True)
    if isinstance(value, (tuple, list)):
        return ",".join(str(v) for v in value)
    return str(value)


def flag_name(field_name: str) -> str:
    """``--replan-every`` for the field ``replan_every``."""
    return "--" + field_name.replace("_", "-")


@cache
def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of dataclass ``cls`` (and its bases), one paragraph."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object or not hasattr(klass, "__dataclass_fields__"):
            continue
        body = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0]
        assert isinstance(body, ast.ClassDef)
        for stmt, after in zip(body.body, body.body[1:]):
            if (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)
                    and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                    and isinstance(after.value.value, str)):
                docs[stmt.target.id] = " ".join(after.value.value.split())
    return docs


class _Once(argparse.Action):
    """Store a flag's value, refusing it given twice: argparse keeps the last, so that a
    second value (a driver's flags plus the user's) would silently replace the first."""

    def __init__(self, *args: Any, switch: bool = False, **kwargs: Any) -> None:
        self.switch = switch
        if switch:
            kwargs["nargs"] = 0
        super().__init__(*args, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option: str | None = None) -> None:
        seen = namespace.__dict__.setdefault("_given", {})
        if self.dest in seen:
            shown = "" if self.switch else f" ({seen[self.dest]} and {values})"
            parser.error(f"{option} given twice{shown}; give it once")
        seen[self.dest] = values
        setattr(namespace, self.dest, True if self.switch else values)


def _field(name: str) -> Any:
    """The :class:`LauncherFlags` field of flag ``name`` (``--replan-every``)."""
    wanted = name[2:].replace("-", "_")
    return next(f for f in fields(LauncherFlags) if f.name == wanted)


def flag_keywords() -> dict[str, dict[str, Any]]:
    """Every launcher flag but ``--env`` with its ``add_argument`` keywords, in ``--help``
    order: for the tools that pass the launchers' flags on (compare, sweep)."""
    return {flag_name(f.name): _keywords(f) for f in fields(LauncherFlags)
            if not f.metadata["launcher"]}


def _keywords(f: Any, cls: type = LauncherFlags) -> dict[str, Any]:
    """``add_argument`` keywords of field ``f`` of ``cls``: its metadata and its help."""
    return {**f.metadata["keywords"], "help": field_docs(cls)[f.name].format(**HELP_VALUES)}


def add_flag(parser: argparse.ArgumentParser | argparse._ArgumentGroup, name: str,
             **changes: Any) -> None:
    """Add launcher flag ``name`` to ``parser``; ``changes`` replace its keywords (another
    default, with the help that says so)."""
    parser.add_argument(name, **{**_keywords(_field(name)), **changes})


def add_fields(parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type,
               names: Sequence[str] | None = None) -> None:
    """Add the flags of dataclass ``cls``'s fields (all, or ``names``), each given at most
    once (:class:`_Once`)."""
    for f in fields(cls):
        if names is not None and f.name not in names:
            continue
        keywords = _keywords(f, cls)
        switch = keywords.pop("action", None) == "store_true"
        if switch:
            keywords["default"] = False
        parser.add_argument(flag_name(f.name), action=_Once, switch=switch, **keywords)


def read_command_line(launcher: Launcher, argv: Sequence[str], raising: bool = False
                      ) -> tuple[argparse.ArgumentParser, LauncherFlags]:
    """``launcher``'s parser and ``argv`` parsed by it into the dataclass of its flags
    (:attr:`Launcher.flags`); a bad flag exits 2 in one line, or with ``raising`` is a
    ValueError of that line."""
    parser = (launcher.parser or launcher_parser)(launcher)
    if raising:
        parser.error = _raise  # type: ignore[method-assign]
    return parser, parse_flags(parser, argv, launcher.flags or LauncherFlags)


def _raise(message: str) -> NoReturn:
    """A parser's ``error`` that raises its message (:func:`read_command_line`'s ``raising``)."""
    raise ValueError(message)


def parse_flags(parser: argparse.ArgumentParser, argv: Sequence[str],
                flags: type[LauncherFlags] = LauncherFlags) -> LauncherFlags:
    """``argv`` parsed by ``parser`` (:func:`launcher_parser`'s) into ``flags``, the dataclass
    the parser was made from."""
    return flags.from_namespace(parser.parse_args(list(argv)))


def launcher_parser(launcher: Launcher, flags: type[LauncherFlags] = LauncherFlags
                    ) -> CleanParser:
    """The flags of ``python -m runs.<family>``: :class:`LauncherFlags` (``flags``, a subclass
    with more), with ``--env``'s choices the launcher's."""
    env_help = "; ".join(f"{k}: {v}" for k, v in launcher.envs.items())
    p = CleanParser(prog=launcher.prog, description="Run PETS (probabilistic ensembles with "
                    "trajectory sampling) and write trials.csv, config.json and learning_curve.png.")
    for f in fields(LauncherFlags):
        if f.metadata["launcher"]:
            p.add_argument(flag_name(f.name), action=_Once, default=launcher.default_env,
                           choices=tuple(launcher.envs),
                           help=f"task variant ({env_help}) (default: %(default)s)")
        else:
            add_fields(p, LauncherFlags, [f.name])
    return p
