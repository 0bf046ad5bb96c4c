"""The dynamics models a run can use, by name: the registry.

A model is one :class:`ModelEntry` in :data:`MODELS`: where its config lives in a preset, how
it is built, and how many torch threads it runs with. The command lines, the presets, the
benchmark and the comparison read it from here, so a further model needs no list of its own
elsewhere (only its config in the presets, which hold every model's hyperparameters).

Its entry is also the one thread policy of a run of the model: torch's threads
(:meth:`ModelEntry.threads`), whether XLA's work stays on one thread
(:meth:`ModelEntry.one_xla_thread`) and the environment a worker process gets for it
(:meth:`ModelEntry.worker_env`); the runner, the tools that load a run's model, the benchmark
and the sweep's Ray workers all apply it from here, with :data:`XLA_SHARED_GPU` where torch and
JAX share a GPU.
"""
from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from pets_torch.dynamics import DynamicsModel
from pets_torch.loop import Streams
from pets_torch.mpc import PlannerConfig
from pets_torch.tasks.task import Task


def _no_check(config: Any, planner: PlannerConfig) -> None:
    """Any planner settings suit the model."""


@dataclass(frozen=True)
class ModelEntry:
    """One registered dynamics model."""

    summary: str
    """One line for ``--help``: what the model is."""
    preset_field: str
    """The :class:`runs.launch.presets.Preset` field holding this model's config."""
    factory: Callable[[Task, Any, Streams, str], DynamicsModel]
    """``factory(task, config, streams, device)``: the model sized for the task, initialised
    from ``streams.init``. Imports the model's framework only when called."""
    default_threads: int | None = None
    """torch threads when ``--threads`` is not given; None leaves torch's default (all cores)."""
    uses_xla: bool = False
    """Whether the model computes with JAX, whose XLA pool ``--threads 1`` must also keep to one
    core (:func:`keep_xla_to_one_thread`)."""
    check: Callable[[Any, PlannerConfig], None] = _no_check
    """``check(config, planner)`` raises ValueError where the planner cannot drive the model, so
    a command line fails before any run starts, not at the first plan."""

    def threads(self, flag: int | None) -> int | None:
        """torch threads for ``--threads flag``: the flag, else :attr:`default_threads`."""
        return flag if flag is not None else self.default_threads

    def one_xla_thread(self, flag: int | None, shared: bool = False) -> bool:
        """Whether a run of ``--threads flag`` keeps XLA's work to one thread
        (:func:`keep_xla_to_one_thread`): only a model that :attr:`uses_xla`, and only with
        ``--threads 1`` or, ``shared``, on a machine that other runs share (Ray's workers), since
        XLA sizes its pool from the machine, not from the run. The model's default thread count
        on a machine of its own leaves XLA's pool as it is."""
        return self.uses_xla and (flag == 1 or shared)

    def worker_env(self, threads: int, gpu: bool) -> dict[str, str]:
        """Environment of a process not started yet that runs this model on ``threads`` CPUs
        beside other runs (a Ray worker): OpenMP's threads and, for a model that uses XLA, its
        work on one thread (:meth:`one_xla_thread` of a shared machine; XLA ignores
        ``OMP_NUM_THREADS`` and has no flag for its pool's size) and, on a ``gpu``,
        :data:`XLA_SHARED_GPU`."""
        env = {"OMP_NUM_THREADS": str(threads)}
        if self.one_xla_thread(threads, shared=True):
            env["XLA_FLAGS"] = XLA_ONE_THREAD
        if gpu and self.uses_xla:
            env.update(XLA_SHARED_GPU)
        return env


def _ensemble(task: Task, config: Any, streams: Streams, device: str) -> DynamicsModel:
    from pets_torch.ensemble import ProbabilisticEnsemble

    return ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim, config, streams.init, device)


def _check_ensemble(config: Any, planner: PlannerConfig) -> None:
    """Trajectory sampling gives every member the same number of particles."""
    if planner.propagation != "expectation" and planner.num_particles % config.num_members:
        raise ValueError(f"num_particles={planner.num_particles} must be a multiple of "
                         f"num_members={config.num_members}")


def _epinet(task: Task, config: Any, streams: Streams, device: str) -> DynamicsModel:
    from bridge import EpinetDynamics, EpinetEnsemble  # imports jax: only for an epinet run

    seed = int(torch.randint(2**31, (1,), generator=streams.init, device=streams.init.device))
    if config.num_bases > 1:
        return EpinetEnsemble(task.model_in_dim, task.model_out_dim, config, seed, device)
    return EpinetDynamics(task.model_in_dim, task.model_out_dim, config, seed, device)


def _check_epinet(config: Any, planner: PlannerConfig) -> None:
    """Trajectory sampling gives every base the same number of particles."""
    if planner.propagation != "expectation" and planner.num_particles % config.num_bases:
        raise ValueError(f"num_particles={planner.num_particles} must be a multiple of "
                         f"num_bases={config.num_bases}")


MODELS: dict[str, ModelEntry] = {
    "ensemble": ModelEntry(
        "PyTorch probabilistic ensemble of B members", "ensemble", _ensemble,
        check=_check_ensemble,
    ),
    "epinet": ModelEntry(
        "JAX epinet (one base network plus an index-conditioned epinet) called through the "
        "DLPack bridge (num_bases > 1: several, each its own base network)", "epinet",
        _epinet, check=_check_epinet,
        # Its torch side is small elementwise work; spinning OpenMP threads would take the
        # cores from XLA's pool (310 vs 380 ms per fast-preset action on 2 cores).
        default_threads=1, uses_xla=True,
    ),
    "epinets": ModelEntry(
        "several JAX epinets, each its own base network, epinet and prior, mixed as an "
        "ensemble: the epinet's settings with as many bases as the ensemble has members",
        "epinets", _epinet, check=_check_epinet, default_threads=1, uses_xla=True,
    ),
}
"""Registered models by name (the ``--model`` values)."""


def model_entry(name: str) -> ModelEntry:
    """The entry of model ``name``; ValueError naming the choices otherwise."""
    try:
        return MODELS[name]
    except KeyError:
        raise ValueError(f"model '{name}' is not one of {', '.join(MODELS)}") from None


def build_model(name: str, task: Task, config: Any, streams: Streams,
                device: str) -> DynamicsModel:
    """The dynamics model ``name`` sized for ``task``, built from its ``config`` (the run's
    :attr:`runs.launch.settings.RunSettings.model_config`)."""
    return model_entry(name).factory(task, config, streams, device)


XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false"
"""The XLA flag that runs XLA:CPU's work on the calling thread instead of its own pool."""

XLA_SHARED_GPU = {"XLA_PYTHON_CLIENT_PREALLOCATE": "false"}
"""What JAX is told, before it is imported, where torch uses the same GPU: allocate as it goes,
instead of taking 75% of the memory at start and leaving torch's planner (or another run on the
GPU: Ray's fractions share a GPU, not its memory) short."""


def keep_xla_to_one_thread() -> bool:
    """Add :data:`XLA_ONE_THREAD` to ``XLA_FLAGS`` so that an epinet run of ``--threads 1``
    uses one core, as torch does (XLA sizes its pool from the machine, not from torch's
    threads). It must happen before jax is first imported: False, and nothing changed, when jax
    is loaded already or ``XLA_FLAGS`` already sets the multi-threading flag."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "jax" in sys.modules or "xla_cpu_multi_thread_eigen" in flags:
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {XLA_ONE_THREAD}".strip()
    return True


def default_threads(name: str) -> int | None:
    """torch threads for model ``name`` when ``--threads`` is not given (None: all cores)."""
    return model_entry(name).default_threads


def one_xla_thread(threads_flag: int | None, model: str | None) -> bool:
    """Whether ``--threads threads_flag`` asks XLA for one thread too
    (:meth:`ModelEntry.one_xla_thread` of model ``model``; None or a model not registered: not
    known yet, so as any registered model would)."""
    if model is not None and model in MODELS:
        return MODELS[model].one_xla_thread(threads_flag)
    return any(entry.one_xla_thread(threads_flag) for entry in MODELS.values())


def use_cpu_threads(threads: int | None, xla_too: bool) -> None:
    """Give torch ``threads`` intra-op threads (None: leave them) and, with ``xla_too``
    (:func:`one_xla_thread`), XLA's work one thread (:func:`keep_xla_to_one_thread`): the one
    place where the launchers and the tools that load a run's model set their threads."""
    if threads is not None:
        torch.set_num_threads(threads)
    if xla_too:
        keep_xla_to_one_thread()


def share_gpu_with_jax(device: str) -> None:
    """Before jax is imported: on a GPU (``device`` ``cuda``), :data:`XLA_SHARED_GPU` (a
    setting already in the environment wins)."""
    if device == "cuda":
        for key, value in XLA_SHARED_GPU.items():
            os.environ.setdefault(key, value)
