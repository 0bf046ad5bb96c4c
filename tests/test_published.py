"""Reproductions of the published PETS figures (tier ``long``: hours; not in CI, run with
``pytest -m long``). They run on CUDA when torch sees a GPU, else on the CPU.

- ``paper`` preset, ensemble, seed 0: the published figure less its tolerance
  (``runs/data/published_pets.json``). GPU-sized: about 6 s per planned action on the 2-core
  development CPU, so on a CPU a cartpole run alone takes hours.
- ``fast`` preset, 100 trials: the ensemble's best return on every seed 0-2 at least the
  published figure less its tolerance (reacher3d >= -55, pusher >= -87), and the epinet's best
  within 10% (of the absolute value) of the ensemble's on the same seed. On one core of the
  2-core development CPU, beside another run on the other core (2026-12-15), an ensemble run
  took 1.7-2.5 hours on pusher (seeds 0-2) and 3.1 hours on reacher3d (seed 1, 400
  candidates); the pusher epinet took 3.4 hours (float32 planning) and 2.0 hours (bf16 base
  matmuls, the preset). So the three ensemble tests of a task take 5-9 hours on such a CPU,
  and each pusher epinet test, which runs the ensemble too, 4-6 hours. ``docs/results.md`` has the wall time
  of every recorded run, ``docs/benchmarks.md`` the cost per trial. Since 2026-12-21 the
  reacher3d fast preset plans with iCEM, at about a third of that CEM's time per step.

Cartpole at the fast preset is also checked in CI (tests/test_learning.py).
"""
import pytest
import torch

from pets_torch.loop import Streams, run_pets
from pets_torch.tasks import make_task
from runs.launch.models import default_threads
from runs.launch.presets import get_preset, make_model, on_device
from runs.rundir.published import published_figures

DEVICE = "cuda" if torch.cuda.is_available() else "cpu"
EPINET_SHARE = 0.10
"""The epinet's best return may trail the ensemble's by this share of its absolute value."""


def best_return(task_name: str, preset_name: str, model_name: str, seed: int, trials: int) -> float:
    """Best MPC return of one run, made as the launcher makes it (threads included)."""
    task = make_task(task_name)
    preset = on_device(get_preset(task_name, preset_name), DEVICE)  # --dtype auto
    streams = Streams.from_seed(seed, DEVICE)
    threads = torch.get_num_threads()
    if DEVICE == "cpu" and default_threads(model_name) is not None:
        torch.set_num_threads(default_threads(model_name))
    try:
        model = make_model(model_name, task, preset, streams, DEVICE)
        results = run_pets(task, model, preset.planner, trials, streams, DEVICE)
    finally:
        torch.set_num_threads(threads)
    return max(r.ret for r in results[1:])


@pytest.mark.long
@pytest.mark.parametrize("task_name", ["cartpole", "reacher3d", "pusher", "halfcheetah"])
def test_paper_preset_reaches_published_figure(task_name):
    fig = published_figures()[task_name]
    best = best_return(task_name, "paper", "ensemble", 0, fig["trials"])
    assert best >= fig["return"] - fig["tolerance"], (task_name, best)


@pytest.mark.long
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("task_name", ["reacher3d", "pusher"])
def test_fast_preset_ensemble_reaches_published_figure(task_name, seed):
    fig = published_figures()[task_name]
    best = best_return(task_name, "fast", "ensemble", seed, fig["trials"])
    assert best >= fig["return"] - fig["tolerance"], (task_name, seed, best)


@pytest.mark.long
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("task_name", ["reacher3d", "pusher"])
def test_fast_preset_epinet_within_a_tenth_of_the_ensemble(task_name, seed):
    trials = published_figures()[task_name]["trials"]
    ensemble = best_return(task_name, "fast", "ensemble", seed, trials)
    epinet = best_return(task_name, "fast", "epinet", seed, trials)
    assert epinet >= ensemble - EPINET_SHARE * abs(ensemble), (task_name, seed, epinet, ensemble)
