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
@pytest.mark.parametrize("model_name", ["ensemble", "epinet"])
def test_learns_cartpole_swingup_fast_preset(model_name):
    """Fast preset, seed 0, 6 MPC trials: the best return must reach 150 (of at most 200).

    Why these numbers: with the fast preset seed 0 passes 170 at trial 4 for the ensemble and
    trial TBD for the epinet (README); random actions score about -5 and a model that has not
    learnt the swing-up scores under ~90 (trials 1-3), so 150 within 6 trials catches a real
    regression in the model, the planner or the task, at a few minutes of CI per model.
    """
    torch.manual_seed(0)  # nothing may depend on it; guards against hidden global RNG use
    task = make_task("cartpole")
    preset = get_preset("cartpole", "fast")
    streams = Streams.from_seed(0)
    model = make_model(model_name, task, preset, streams, "cpu")
    results = run_pets(task, model, preset.planner, CARTPOLE_TRIALS, streams)
    best = max(r.ret for r in results[1:])
    assert best >= CARTPOLE_THRESHOLD, [round(r.ret, 1) for r in results]
