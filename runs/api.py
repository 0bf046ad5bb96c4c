"""PETS on an env of one's own, from Python: :func:`run`.

``run(env, reward_fn)`` checks everything first (one-line ValueError), then returns a
:class:`PetsRun`, an iterator that runs PETS trial by trial as it is iterated and yields each
trial's :class:`~pets_torch.loop.TrialResult` as it ends. It builds the typed flags of
``python -m runs.custom`` (:class:`runs.launch.custom_launcher.CustomFlags`) with no command line in
between, resolves them as that command does, and with ``out`` writes the launchers' run
directory, which ``python -m runs.custom --resume``, ``runs.evaluate``, ``runs.video``,
``runs.record`` and TensorBoard read. A run directory rebuilds its env and functions by name:
give an env id (or an instance made by ``gymnasium.make``) and functions defined at the top
level of an importable module. With ``out``, an env or function
without such a name (a lambda, a local function, one defined in ``__main__``) is refused before
the first trial, since those tools could not rebuild its run; without ``out`` it runs.
"""
from __future__ import annotations

import importlib
import json
import queue
import threading
import warnings
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym

from pets_torch.loop import Hooks, Streams, TrialResult, run_pets
from pets_torch.tasks.task import RewardFn, TerminationFn
from runs.launch import runner
from runs.launch.custom_launcher import (
    LAUNCHER,
    UNNAMED,
    CustomFlags,
    CustomRunSettings,
    EnvSource,
    custom_settings,
)
from runs.launch.presets import make_model

PLANNER_KEYS = CustomFlags.group("planner")
"""What ``planner`` may set; each is the launchers' flag of that name (``--replan-every``...)."""
TRAINING_KEYS = CustomFlags.group("training")
"""What ``training`` may set, likewise (``epinet_hidden`` a sequence of widths)."""


class _Stop(Exception):
    """Raised in the worker to end a run whose iterator was closed."""


class PetsRun(Iterator[TrialResult]):
    """A checked run that has not started: iterating it runs PETS and yields each trial's
    record (trial 0, the random-action episode, first) as it ends.

    The trials run in a worker thread while the caller handles the last record; closing the
    iterator early (``close()``, ``break`` out of a ``with``) stops the run after the trial in
    progress. Errors inside the run are raised from ``next()``."""

    def __init__(self, settings: CustomRunSettings, write: bool) -> None:
        self.settings = settings
        """Every resolved setting (``config.json`` is ``settings.config()``)."""
        self.run_dir: Path | None = None
        """The run directory, once the run has started with ``out`` given; None without."""
        self.results: list[TrialResult] = []
        """The records yielded so far."""
        self._write = write
        self._queue: queue.Queue[Any] = queue.Queue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._done = False

    def __iter__(self) -> PetsRun:
        return self

    def __next__(self) -> TrialResult:
        if self._done:
            raise StopIteration
        if self._thread is None:
            self._thread = threading.Thread(target=self._work, daemon=True, name="pets-run")
            self._thread.start()
        try:
            item = self._queue.get()
        except BaseException:  # Ctrl-C while waiting: the run stops after its current trial
            self.close()
            raise
        if isinstance(item, TrialResult):
            self.results.append(item)
            return item
        self._done = True
        self._thread.join()
        if isinstance(item, BaseException):
            raise item
        raise StopIteration

    def close(self) -> None:
        """Stop the run after the trial in progress and wait for it."""
        self._stop.set()
        self._done = True
        if self._thread is not None:
            self._thread.join()

    def __enter__(self) -> PetsRun:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _on_trial(self, result: TrialResult) -> None:
        if self._stop.is_set():
            raise _Stop
        self._queue.put(result)

    def _work(self) -> None:
        try:
            if self._write:
                runner.run(self.settings, on_start=self._started, on_trial=self._on_trial)
            else:
                _run_in_memory(self.settings, self._on_trial)
        except _Stop:
            pass
        except BaseException as err:  # noqa: BLE001 - handed to the caller's next()
            self._queue.put(err)
            return
        self._queue.put(None)

    def _started(self, run_dir: Path) -> None:
        self.run_dir = run_dir


def _run_in_memory(settings: CustomRunSettings, on_trial: Callable[[TrialResult], None]) -> None:
    """``runs.launch.runner.run``'s PETS without its files: the same threads, model, streams
    and loop."""
    runner.use_threads(settings)
    streams = Streams.from_seed(settings.seed, settings.device)
    model = make_model(settings.model, settings.task, settings.preset, streams, settings.device)
    run_pets(settings.task, model, settings.preset.planner, settings.preset.trials, streams,
             settings.device, hooks=Hooks(on_trial=on_trial), eval_every=settings.eval_every)


def function_name(fn: Callable[..., Any]) -> str:
    """``module:qualname`` when importing that gives ``fn`` back, else :data:`runs.launch.custom_launcher.UNNAMED`
    text that says what it is (a lambda, a closure, a function of ``__main__``)."""
    module, qualname = getattr(fn, "__module__", None), getattr(fn, "__qualname__", None)
    if module and qualname and module != "__main__" and "<" not in qualname:
        try:
            obj: Any = importlib.import_module(module)
            for part in qualname.split("."):
                obj = getattr(obj, part)
        except Exception:  # noqa: BLE001 - not importable by name: unnamed below
            obj = None
        if obj is fn:
            return f"{module}:{qualname}"
    name = str(getattr(fn, "__name__", type(fn).__name__)).strip("<>")  # <lambda>: lambda
    return f"{UNNAMED}{name} of {module}>"


def _env_name(env: gym.Env) -> tuple[str, dict[str, Any]]:
    """``(id, kwargs)`` that ``gymnasium.make`` rebuilds ``env`` from (the same wrappers), or
    :data:`runs.launch.custom_launcher.UNNAMED` text and no kwargs."""
    spec = getattr(env, "spec", None)
    if spec is not None and spec.id:
        try:
            kwargs = json.loads(json.dumps(spec.kwargs))  # only JSON survives in argv.json
            twin = gym.make(spec.id, **kwargs)
            same = str(twin) == str(env)
            twin.close()
            if same:
                return spec.id, kwargs
        except Exception:  # noqa: BLE001 - not rebuildable by name: unnamed below
            pass
    return f"{UNNAMED}env instance {type(env.unwrapped).__name__}>", {}


def _mapping_fields(values: Mapping[str, Any] | None, keys: tuple[str, ...],
                    what: str) -> dict[str, Any]:
    """``values`` as :class:`~runs.launch.custom_launcher.CustomFlags` fields (a sequence of widths a
    tuple); ValueError naming a key that is not one of ``keys``."""
    for key in values or {}:
        if key not in keys:
            raise ValueError(f"{what} key '{key}' is not one of {', '.join(keys)}")
    return {k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in (values or {}).items()}


def _env_source(env: str | gym.Env, reward_fn: RewardFn, termination_fn: TerminationFn | None,
                env_kwargs: Mapping[str, Any] | None) -> EnvSource:
    """The env and functions of :func:`run`, named as ``argv.json`` will name them; ValueError
    for an env that is neither an id nor an instance, or a function that is not callable."""
    if isinstance(env, str):
        env_id, instance, kwargs = env, None, dict(env_kwargs or {})
    elif isinstance(env, gym.Env):
        if env_kwargs:
            raise ValueError("env_kwargs goes with an env id, not an env instance")
        instance = env
        env_id, kwargs = _env_name(env)
    else:
        raise ValueError(f"env must be a gymnasium id or a gymnasium.Env, not a "
                         f"{type(env).__name__}")
    for what, fn in (("reward_fn", reward_fn), ("termination_fn", termination_fn)):
        if fn is not None and not callable(fn):
            raise ValueError(f"{what} is a {type(fn).__name__}, not a function")
    return EnvSource(
        env_id=env_id, reward_fn=reward_fn, reward=function_name(reward_fn),
        termination_fn=termination_fn,
        termination=None if termination_fn is None else function_name(termination_fn),
        env_kwargs=tuple(sorted(kwargs.items())), env=instance)


def _out_dir(out: str | Path | None) -> Path | None:
    """``out`` made as a directory (ValueError where it cannot be); None without one."""
    if out is None:
        return None
    try:
        Path(out).mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"out={out}: cannot make a run directory there "
                         f"({err.strerror or err})") from None
    return Path(out)


def run(env: str | gym.Env, reward_fn: RewardFn, *, model: str = "ensemble",
        termination_fn: TerminationFn | None = None, preset: str = "fast",
        trials: int | None = None, seed: int = 0, out: str | Path | None = None,
        planner: Mapping[str, Any] | None = None, training: Mapping[str, Any] | None = None,
        episode_length: int | None = None, env_kwargs: Mapping[str, Any] | None = None,
        eval_every: int = 0, device: str = "cpu", threads: int | None = None,
        dtype: str = "auto", tensorboard: bool = True, progress: bool = False) -> PetsRun:
    """PETS on ``env`` (a gymnasium id or instance; Box observations, a bounded Box action)
    with ``reward_fn(obs [N, o], act [N, a], next_obs [N, o]) -> float32 [N]`` and optionally
    ``termination_fn(...) -> bool [N]`` (default: never; the TimeLimit ends episodes).

    ``model`` is ``ensemble`` or ``epinet``; ``preset`` ``fast`` or ``paper``, derived from the
    env's sizes (:func:`runs.launch.presets.derived_preset`); ``planner`` and ``training`` override it
    (keys :data:`PLANNER_KEYS`, :data:`TRAINING_KEYS`, as the launchers' flags). ``trials``:
    MPC trials after the random one (default: the preset's). ``out``: the parent of a fresh
    run directory as the launchers write it; None writes nothing. The remaining arguments are
    the launchers' flags of the same names.

    Raises ValueError (one line) before any trial for an env that cannot be made or planned in,
    bad settings, an env or function a run directory could not name again (with ``out``:
    :func:`unnamed_errors`), or functions that raise or return the wrong shape, dtype or device
    on a probe batch; warns (one line each) where they disagree with the env's own reward or
    ``terminated`` on random transitions. Returns the not yet started :class:`PetsRun`."""
    source = _env_source(env, reward_fn, termination_fn, env_kwargs)
    unnamed = unnamed_errors(source) if out is not None else []
    if unnamed:  # before the probe and the run directory: nothing is run or written
        raise ValueError(unnamed[0])
    where = _out_dir(out)
    flags = CustomFlags(
        env="custom", env_id=source.env_id, reward=source.reward, termination=source.termination,
        env_kwargs=dict(source.env_kwargs) or None, model=model, preset=preset, seed=seed,
        device=device, dtype=dtype, eval_every=eval_every, no_progress=not progress,
        trials=trials, episode_length=episode_length, threads=threads,
        no_tensorboard=not tensorboard, out=where or Path("results"),
        **_mapping_fields(planner, PLANNER_KEYS, "planner"),
        **_mapping_fields(training, TRAINING_KEYS, "training"))
    flags.checked()
    # argv.json records the command line that would start the same run
    settings = custom_settings(LAUNCHER, flags, flags.argv(), source)
    for line in settings.probe_warnings:
        warnings.warn(line, stacklevel=2)
    return PetsRun(settings, write=out is not None)


def unnamed_errors(source: EnvSource) -> list[str]:
    """One line per env or function of ``source`` that a run directory could not name again (a
    lambda, a local function, a function of ``__main__``), saying how to name it: ``--resume``,
    ``runs.evaluate`` and ``runs.video`` rebuild a run from those names, so :func:`run` with
    ``out`` refuses such a run before its first trial."""
    fixes = {"env": "register the env with gymnasium and pass its id",
             "reward_fn": "define it at the top level of a module and import it from there "
                          "(the run directory then names it module:function)"}
    named = (("env", source.env_id), ("reward_fn", source.reward),
             ("termination_fn", source.termination))
    return [f"{what} {name} has no importable name, so runs.evaluate, runs.video and "
            f"runs.custom --resume could not rebuild the run from its directory: "
            f"{fixes.get(what, fixes['reward_fn'])}, or pass out=None to run without one"
            for what, name in named if name is not None and name.startswith(UNNAMED)]
