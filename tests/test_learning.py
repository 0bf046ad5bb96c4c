"""Learning regressions: PETS must still learn the cartpole swing-up (tier: slow, in CI)."""
import pytest
import torch

from pets_torch.loop import Hooks, Streams, TrialResult, run_pets
from pets_torch.tasks import make_task
from runs.launch.models import default_threads
from runs.launch.presets import get_preset, make_model, on_device

CARTPOLE_TRIALS = 5
CARTPOLE_THRESHOLD = 150.0


class _Reached(Exception):
    """Raised by the trial hook once an MPC trial reaches the threshold."""


def _until_threshold(results: list[TrialResult]) -> Hooks:
    """Hooks that keep each finished trial in ``results`` and stop the run at the first MPC
    trial (not the random trial 0) whose return reaches the threshold: the later trials, the
    most expensive (the most data to fit), cannot change the verdict."""
    def on_trial(result: TrialResult) -> None:
        results.append(result)
        if result.trial > 0 and result.ret >= CARTPOLE_THRESHOLD:
            raise _Reached

    return Hooks(on_trial=on_trial)


@pytest.mark.slow
@pytest.mark.parametrize("model_name", ["ensemble", "epinet"])
def test_learns_cartpole_swingup_fast_preset(model_name):
    """Fast preset, seed 0, 5 MPC trials: the best return must reach 150 (of at most 200). The
    run stops at the first trial that does: the later ones cannot change the verdict.

    Why these numbers: on seed 0 the ensemble scored 20, 64, 163, 179, 179 in trials 1-5 and
    the epinet 3, 55, 142, 122, 167 (docs/hybrid.md, at commit 75cf3c9, before the member-major
    ordering and the separate measurement stream changed the draws; the full runs passed 170
    at trials 4 and 6; the test still passes after that change). Since the epinet plans with
    bfloat16 matmuls (commit 3c69993) it scores -0.8, 45.3, 158.3, 129.3, 176.3 on seed 0
    (docs/hybrid.md, "Planning with bfloat16 matmuls"). Random
    actions score about -5 and a controller that has not learnt the swing-up stays under ~100,
    so 150 within 5 trials catches a real regression in the model, planner or task, with
    margin for float differences between machines, at about 2.5 (ensemble) and 6 (epinet)
    minutes of CI on the development Xeon (AMX, bfloat16 planning). A CPU without bfloat16
    hardware plans both in float32, as the launchers' ``--dtype auto`` does: on a 2-core AVX2
    EPYC the ensemble's passed in 10-25 minutes and the epinet's in 13 minutes, each beside
    two other processes (all 5 trials, before the run stopped at the threshold). On a 2-core
    AMD EPYC with AVX-512 BF16 (Zen 4, bfloat16 planning, commit 1b52b9e) the epinet scored
    12.6, 70.6, 118.0, 145.9, 177.3: it passes there at its last trial, in 370 s of an idle
    core pinned to the test's worker (the suite's longest test; the ensemble's took 220 s).
    """
    torch.manual_seed(0)  # nothing may depend on it; guards against hidden global RNG use
    threads = torch.get_num_threads()
    if default_threads(model_name) is not None:  # as the launcher runs it
        torch.set_num_threads(default_threads(model_name))
    task = make_task("cartpole")
    preset = on_device(get_preset("cartpole", "fast"), "cpu")  # the launcher's --dtype auto
    streams = Streams.from_seed(0)
    model = make_model(model_name, task, preset, streams, "cpu")
    results: list[TrialResult] = []
    try:
        run_pets(task, model, preset.planner, CARTPOLE_TRIALS, streams,
                 hooks=_until_threshold(results))
    except _Reached:
        pass
    finally:
        torch.set_num_threads(threads)
    best = max(r.ret for r in results[1:])
    assert best >= CARTPOLE_THRESHOLD, [round(r.ret, 1) for r in results]
