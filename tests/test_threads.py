"""The one place runs and tools set their CPU threads: torch's, and XLA's for a JAX model."""
from __future__ import annotations

import pytest

from runs.launch import models


@pytest.mark.parametrize("threads, model, expected", [
    (1, "epinet", True), (1, "epinets", True),   # JAX models: XLA on one core too
    (1, "ensemble", False),                      # torch only: XLA is never loaded
    (1, None, True),                             # a model not known yet: as if it used XLA
    (2, "epinet", False), (None, "epinet", False)])  # more, or the model's default: XLA's pool
def test_xla_gets_one_thread_only_for_an_explicit_one_and_a_jax_model(threads, model, expected):
    assert models.one_xla_thread(threads, model) is expected


def test_use_cpu_threads_sets_torch_and_asks_xla_only_when_told(monkeypatch):
    calls: list[str] = []
    monkeypatch.setattr(models.torch, "set_num_threads", lambda n: calls.append(f"torch {n}"))
    monkeypatch.setattr(models, "keep_xla_to_one_thread", lambda: calls.append("xla") or True)
    models.use_cpu_threads(1, True)
    models.use_cpu_threads(3, False)
    models.use_cpu_threads(None, False)
    assert calls == ["torch 1", "xla", "torch 3"]
