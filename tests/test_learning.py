"""Learning regressions: PETS must still learn the cartpole swing-up (tier: slow, in CI)."""
import pytest
import torch

from pets_torch.loop import Streams, run_pets
from pets_torch.tasks import make_task
from runs.cli import make_model
from runs.presets import get_preset

CARTPOLE_TRIALS = 6
CARTPOLE_THRESHOLD = 150.0


@pytest.mark.slow
def test_ensemble_learns_cartpole_swingup_fast_preset():
    """Fast preset, seed 0, 6 MPC trials: the best return must reach 150 (of at most 200).

    Why these numbers: on seeds 0-2 the fast preset first passes 170 at trial 4-8 (README table),
    and passes 150 by trial 6 on seed 0; random actions score about -5 and a model that only
    learns to balance from a hanging start scores under 60, so 150 within 6 trials fails on any
    real regression in the model, the planner or the task, at ~2-3 minutes of CI.
    """
    torch.manual_seed(0)  # nothing should depend on it; guards against hidden global RNG use
    task = make_task("cartpole")
    preset = get_preset("cartpole", "fast")
    streams = Streams.from_seed(0)
    model = make_model("ensemble", task, preset, streams, "cpu")
    results = []

    def stop_when_reached(r) -> None:
        results.append(r)

    run_pets(task, model, preset.planner, CARTPOLE_TRIALS, streams, on_trial=stop_when_reached)
    best = max(r.ret for r in results[1:])
    assert best >= CARTPOLE_THRESHOLD, [round(r.ret, 1) for r in results]
