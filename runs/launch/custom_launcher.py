"""``python -m runs.custom --env-id ID --reward MODULE:FUNCTION``: PETS on any gymnasium env.

The env needs Box observation and action spaces (the action box bounded); the reward (and the
optional termination) is a torch function ``(obs [N, o], act [N, a], next_obs [N, o]) -> [N]``
written for batches, named as ``module:function`` so that a run directory can rebuild it
(``config.json`` keeps the names, ``--resume``, ``runs.evaluate`` and ``runs.video`` import them
again). Every task launcher's flag works here too; the env's sizes, action box and episode
length come from the env, and the preset is derived from its sizes
(:func:`runs.launch.presets.derived_preset`). Before any trial the functions run on a batch of random
transitions: a wrong shape, dtype or device is one line and exit code 2, and where they
disagree with the env's own reward or ``terminated`` a one-line warning says by how much.
"""
from __future__ import annotations

import argparse
import importlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import gymnasium as gym
import torch

from pets_torch.tasks.custom_env import copying_factory, custom_task, probe, time_limit
from pets_torch.tasks.task import RewardFn, TerminationFn
from runs.argtypes import CleanParser
from runs.launch.flags import LauncherFlags, add_fields, flag, launcher_parser
from runs.launch.launchers import CUSTOM_PROG, Launcher
from runs.launch.presets import derived_preset
from runs.launch.settings import RunSettings, from_args

PROG = CUSTOM_PROG

UNNAMED = "<"
"""How an ``--env-id``, ``--reward`` or ``--termination`` value the API wrote for an object
without an importable name begins (``<lambda of __main__>``): a run directory cannot rebuild it."""


@dataclass(frozen=True)
class EnvSource:
    """Where a custom run's env and functions come from: names given on a command line, or the
    objects given to :func:`runs.api.run`."""

    env_id: str
    """The gymnasium id (or :data:`UNNAMED` text for an env instance without one)."""
    reward_fn: RewardFn
    """The torch reward."""
    reward: str
    """Its ``module:function`` (or :data:`UNNAMED` text)."""
    termination_fn: TerminationFn | None = None
    """The torch termination, or None: never terminates."""
    termination: str | None = None
    """Its ``module:function`` (or :data:`UNNAMED` text); None without one."""
    env_kwargs: tuple[tuple[str, Any], ...] = ()
    """Keyword arguments for ``gymnasium.make``."""
    env: gym.Env | None = None
    """An env instance to copy instead of ``gymnasium.make(env_id)``; None: make it."""


@dataclass(frozen=True)
class CustomRunSettings(RunSettings):
    """A custom env's run: the launchers' settings plus what rebuilds its env and functions."""

    reward: str = ""
    """The reward's ``module:function``."""
    termination: str | None = None
    """The termination's ``module:function``, or None (never terminates)."""
    env_kwargs: tuple[tuple[str, Any], ...] = ()
    """Keyword arguments for ``gymnasium.make``."""
    preset_source: str = ""
    """How the preset was derived (:func:`runs.launch.presets.derived_preset`)."""
    probe_warnings: tuple[str, ...] = ()
    """One line per function that disagrees with the env on the probe transitions."""

    def config(self) -> dict[str, Any]:
        """The launchers' ``config.json`` plus ``reward``, ``termination``, ``env_kwargs`` and
        ``preset_source``: enough to rebuild the task."""
        config = super().config()
        config.update(json.loads(json.dumps({
            "reward": self.reward, "termination": self.termination,
            "env_kwargs": dict(self.env_kwargs), "preset_source": self.preset_source})))
        return config


def _json_object(text: str) -> dict[str, Any]:
    """An argparse type: a JSON object (``--env-kwargs``)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise argparse.ArgumentTypeError(f"'{text}' is not JSON ({err.msg})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"'{text}' is not a JSON object")
    return value


@dataclass(frozen=True)
class CustomFlags(LauncherFlags):
    """``runs.custom``'s command line: every task launcher's flag and the env's."""

    env_id: str | None = flag(metavar="ID")
    """a gymnasium id (module:Id imports the module that registers it first), with Box
    observation and action spaces; required unless --resume"""
    reward: str | None = flag(metavar="MODULE:FUNCTION")
    """the torch reward reward(obs [N, o], act [N, a], next_obs [N, o]) -> float32 [N], on the
    inputs' device; required unless --resume"""
    termination: str | None = flag(metavar="MODULE:FUNCTION")
    """the torch termination, same arguments -> bool [N] (default: never terminates; the env's
    TimeLimit ends episodes)"""
    env_kwargs: dict[str, Any] | None = flag(type=_json_object, metavar="JSON")
    """keyword arguments for gymnasium.make, a JSON object"""


def custom_parser(launcher: Launcher) -> CleanParser:
    """Every task launcher flag (:func:`runs.launch.flags.launcher_parser`) and the env's."""
    p = launcher_parser(launcher)
    p.description = __doc__.split("\n\n")[0].split(": ", 1)[1]
    for action in p._actions:  # --env names registered tasks; the env here is --env-id's
        if "--env" in action.option_strings:
            action.help = argparse.SUPPRESS
    own = [f.name for f in fields(CustomFlags) if f.name not in LauncherFlags.__dataclass_fields__]
    add_fields(p.add_argument_group("the env and its functions"), CustomFlags, own)
    return p


def load_function(spec: str, flag: str) -> Callable[..., Any]:
    """The function ``module:function`` names (``function`` may be dotted, ``Class.method``);
    ValueError of one line naming ``flag`` when it does not import or is not callable."""
    if spec.startswith(UNNAMED):
        raise ValueError(f"{flag} {spec}: the run was given a Python function without an "
                         "importable name (a lambda, a closure or one defined in __main__), so "
                         "it cannot be rebuilt from its run directory; name it as module:function")
    module_name, sep, name = spec.partition(":")
    if not (sep and module_name and name):
        raise ValueError(f"{flag} {spec!r}: not module:function")
    try:
        obj: Any = importlib.import_module(module_name)
    except Exception as err:  # noqa: BLE001 - a user's module may raise anything on import
        lines = str(err).strip().splitlines()
        raise ValueError(f"{flag} {spec}: cannot import module '{module_name}' "
                         f"({type(err).__name__}{': ' + lines[0] if lines else ''})") from None
    for part in name.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"{flag} {spec}: module '{module_name}' has no '{name}'")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"{flag} {spec}: {module_name}.{name} is a {type(obj).__name__}, "
                         "not a function")
    return obj


def make_env(env_id: str, env_kwargs: dict[str, Any]) -> gym.Env:
    """``gymnasium.make(env_id, **env_kwargs)``; ValueError of one line when it fails."""
    if env_id.startswith(UNNAMED):
        raise ValueError(f"--env-id {env_id}: the run was given an env instance without a "
                         "gymnasium id, so it cannot be rebuilt from its run directory; register "
                         "the env and give its id")
    try:
        return gym.make(env_id, **env_kwargs)
    except Exception as err:  # noqa: BLE001 - NameNotFound, a bad kwarg, an env's own error
        lines = str(err).strip().splitlines()
        raise ValueError(f"--env-id {env_id}: gymnasium cannot make it ({type(err).__name__}"
                         f"{': ' + lines[0] if lines else ''})") from None


def source_from_args(args: CustomFlags) -> EnvSource:
    """The env and functions a command line names; ValueError (one line) when a name does not
    import."""
    env_id, reward = args.env_id, args.reward
    for name, value in (("--env-id", env_id), ("--reward", reward)):
        if value is None:
            raise ValueError(f"{name} is required (or --resume RUN_DIR)")
    assert env_id is not None and reward is not None  # refused above
    termination = (None if args.termination is None
                   else load_function(args.termination, "--termination"))
    return EnvSource(env_id=env_id, reward_fn=load_function(reward, "--reward"),
                     reward=reward, termination_fn=termination, termination=args.termination,
                     env_kwargs=tuple(sorted((args.env_kwargs or {}).items())))


def custom_settings(launcher: Launcher, args: CustomFlags, argv: Sequence[str],
                    source: EnvSource | None = None) -> CustomRunSettings:
    """The settings of a parsed ``runs.custom`` command line (:attr:`Launcher.settings`), with
    the env and functions of ``source`` (default: those the command line names).

    ValueError of one line before anything runs: an env that cannot be made or that PETS cannot
    plan in, a function that does not import, or one that raises or returns the wrong shape,
    dtype or device on the probe batch (:func:`pets_torch.tasks.custom_env.probe`)."""
    source = source or source_from_args(args)
    label = f"--env-id {source.env_id}"
    env = source.env if source.env is not None else make_env(source.env_id, dict(source.env_kwargs))
    try:
        # the env's own length where it has one: from_args applies --episode-length, and the
        # run's name tags it (-len10) as a registered task's does
        task = custom_task(env, source.env_id, source.reward_fn, source.termination_fn,
                           episode_length=time_limit(env) or args.episode_length,
                           env_kwargs=source.env_kwargs,
                           env_factory=None if source.env is None else copying_factory(env),
                           label=label)
    finally:
        if source.env is None:
            env.close()
    preset, preset_source = derived_preset(task.obs_dim, task.act_dim, args.preset)
    settings = from_args(launcher, args, argv, base=(task, preset))
    # probing on a device that is not there would fail before from_args's one line says so
    device = settings.device if settings.device == "cpu" or torch.cuda.is_available() else "cpu"
    generator = torch.Generator().manual_seed(args.seed)  # a stream of its own: the run's are untouched
    report = probe(settings.task, generator, device, reset_seed=args.seed,
                   names=(f"--reward {source.reward}",
                          f"--termination {source.termination}" if source.termination
                          else "the default termination"))
    base = {f.name: getattr(settings, f.name) for f in fields(RunSettings)}
    return CustomRunSettings(**base, reward=source.reward, termination=source.termination,
                             env_kwargs=source.env_kwargs, preset_source=preset_source,
                             probe_warnings=tuple(report.warnings(source.env_id)))


LAUNCHER = Launcher(PROG, {"custom": "the env of --env-id"}, "custom", parser=custom_parser,
                    settings=custom_settings, flags=CustomFlags)
"""The ``runs.custom`` command line; :func:`runs.launch.owners.launcher_for` returns it for a
custom task's name, so the tools that re-resolve a run directory rebuild its env."""

