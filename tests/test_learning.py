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

    Why 150 within 5 trials: random actions score about -5 and a controller that has not learnt
    the swing-up stays under ~100, so the bar catches a real regression in the model, planner
    or task, with margin for float differences between machines.

    Measured with the preset's planner (iCEM), bfloat16 planning, on the 2-core AMD EPYC with
    AVX-512 BF16, returns of trials 1-5: ensemble 18.6, 52.5, 107.1, 166.3 (stopped there);
    epinet 3.9, 72.9, 121.0, 136.1, 164.4. With CEM (200 candidates x 5 iterations; the records
    ``cartpole-{ensemble,epinet}-tsinf-fast-bp0.002-s0``): ensemble 15.1, 62.4, 134.2, 176.8;
    epinet 12.6, 70.6, 118.0, 145.9, 177.3 (both in docs/benchmarks.md, "iCEM with learned
    models"). The epinet's run is the suite's longest
    test. A CPU without bfloat16 hardware plans in float32, as the launchers' ``--dtype auto``
    does; on a 2-core AVX2 EPYC, with CEM and two other processes beside it, the ensemble's run
    took 10-25 minutes and the epinet's 13.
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
