"""The one thread policy, kept by each model's entry (runs/launch/models.py): torch's threads,
XLA's, and a worker's environment; the runner, the tools, the benchmark and Ray apply it."""
from __future__ import annotations

from pathlib import Path

import pytest

from runs.launch import models
from runs.launch.launchers import LAUNCHERS
from runs.launch.settings import resolve

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("threads, model, expected", [
    (1, "epinet", True), (1, "epinets", True),   # JAX models: XLA on one core too
    (1, "ensemble", False),                      # torch only: XLA is never loaded
    (1, None, True),                             # a model not known yet: as if it used XLA
    (2, "epinet", False), (None, "epinet", False)])  # more, or the model's default: XLA's pool
def test_xla_gets_one_thread_only_for_an_explicit_one_and_a_jax_model(threads, model, expected):
    assert models.one_xla_thread(threads, model) is expected
    if model is not None:
        assert models.model_entry(model).one_xla_thread(threads) is expected


def test_use_cpu_threads_sets_torch_and_asks_xla_only_when_told(monkeypatch):
    calls: list[str] = []
    monkeypatch.setattr(models.torch, "set_num_threads", lambda n: calls.append(f"torch {n}"))
    monkeypatch.setattr(models, "keep_xla_to_one_thread", lambda: calls.append("xla") or True)
    models.use_cpu_threads(1, True)
    models.use_cpu_threads(3, False)
    models.use_cpu_threads(None, False)
    assert calls == ["torch 1", "xla", "torch 3"]


@pytest.mark.parametrize("model, default", [("ensemble", None), ("epinet", 1), ("epinets", 1)])
def test_each_entry_gives_its_runs_threads_and_its_workers_environment(model, default):
    entry = models.model_entry(model)
    assert entry.threads(None) == default and entry.threads(3) == 3
    # a machine that runs share (Ray's node): XLA on one thread whatever the run's CPUs
    assert entry.one_xla_thread(4, shared=True) is entry.uses_xla
    xla = {"XLA_FLAGS": models.XLA_ONE_THREAD} if entry.uses_xla else {}
    assert entry.worker_env(4, gpu=False) == {"OMP_NUM_THREADS": "4", **xla}
    gpu = models.XLA_SHARED_GPU if entry.uses_xla else {}
    assert entry.worker_env(4, gpu=True) == {"OMP_NUM_THREADS": "4", **xla, **gpu}


@pytest.mark.parametrize("argv, threads, one_core", [
    (["--model", "ensemble"], None, False), (["--model", "ensemble", "--threads", "1"], 1, False),
    (["--model", "epinet"], 1, False), (["--model", "epinet", "--threads", "1"], 1, True),
    (["--model", "epinet", "--threads", "2"], 2, False)])
def test_a_runs_settings_take_their_threads_from_the_entry(argv, threads, one_core):
    settings = resolve(LAUNCHERS["cartpole"], argv)
    assert (settings.threads, settings.one_core) == (threads, one_core)


def test_the_xla_settings_are_spelled_in_the_model_registry_only():
    """One place for what XLA is told (its one-thread flag, its GPU sharing): no other module
    or script of the packages writes them."""
    spelled = [f"{path.relative_to(ROOT)}: {word}"
               for package in ("pets_torch", "epinet_jax", "bridge", "runs", "tools")
               for path in sorted((ROOT / package).rglob("*"))
               if path.suffix in (".py", ".sh") and path != ROOT / "runs/launch/models.py"
               for word in ("XLA_PYTHON_CLIENT_PREALLOCATE", "xla_cpu_multi_thread_eigen")
               if word in path.read_text()]
    assert not spelled, spelled
