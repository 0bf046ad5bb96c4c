"""Reproductions of the published PETS figures (tier: long, hours; not in CI: ``pytest -m long``).

Cartpole at the fast preset is also checked in CI (tests/test_learning.py)."""
import math

import pytest

from pets_torch.loop import Streams, run_pets
from pets_torch.tasks import make_task
from runs.cli import make_model
from runs.presets import get_preset
from runs.reproduce import published


def test_published_figures_are_recorded_with_sources():
    figures = published()
    assert set(figures) == {"cartpole", "reacher3d", "pusher", "halfcheetah"}
    for fig in figures.values():
        assert math.isfinite(fig["return"]) and fig["trials"] > 0 and fig["tolerance"] > 0
        assert fig["source"]


@pytest.mark.long
@pytest.mark.parametrize("task_name", ["cartpole", "reacher3d", "pusher", "halfcheetah"])
@pytest.mark.parametrize("preset_name", ["paper"])
def test_reaches_published_figure(task_name, preset_name):
    fig = published()[task_name]
    task = make_task(task_name)
    preset = get_preset(task_name, preset_name)
    streams = Streams.from_seed(0)
    model = make_model("ensemble", task, preset, streams, "cpu")
    results = run_pets(task, model, preset.planner, fig["trials"], streams)
    best = max(r.ret for r in results[1:])
    assert best >= fig["return"] - fig["tolerance"], (task_name, best)
