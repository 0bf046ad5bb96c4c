"""The DynamicsModel contract, run on both models: the planner must not care which it gets."""
import math

import numpy as np
import pytest
import torch

from bridge import EpinetDynamics, EpinetEnsemble
from epinet_jax import EpinetConfig
from pets_torch.cem import CEMConfig
from pets_torch.dynamics import DynamicsModel, FitReport
from pets_torch.ensemble import EnsembleConfig, ProbabilisticEnsemble
from pets_torch.mpc import PROPAGATIONS, MPCPlanner, PlannerConfig
from pets_torch.tasks import make_task

IN, OUT = 6, 4


def make(name: str) -> DynamicsModel:
    if name == "ensemble":
        return ProbabilisticEnsemble(IN, OUT, EnsembleConfig(hidden=(32, 32), weight_decays=(1e-5,) * 3,
                                                             epochs=3),
                                     torch.Generator().manual_seed(0))
    if name == "epinets":  # five epinets, each its own base network
        return EpinetEnsemble(IN, OUT, EpinetConfig(hidden=(32, 32), weight_decays=(1e-5,) * 3,
                                                    epochs=3, num_bases=5), seed=0)
    return EpinetDynamics(IN, OUT, EpinetConfig(hidden=(32, 32), weight_decays=(1e-5,) * 3, epochs=3),
                          seed=0)


MODELS = ["ensemble", "epinet", "epinets"]
NAMES = {ProbabilisticEnsemble: "ensemble", EpinetDynamics: "epinet", EpinetEnsemble: "epinets"}


def _data(m: int = 400, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(m, IN, generator=g)
    y = torch.stack([x[:, 0] * x[:, 1], torch.sin(x[:, 2]), 0.5 * x[:, 3], x[:, 4] - x[:, 5]], 1)
    return x, y + 0.05 * torch.randn(m, OUT, generator=g)


@pytest.fixture(params=MODELS)
def model(request) -> DynamicsModel:
    return make(request.param)


def test_is_a_dynamics_model(model):
    assert isinstance(model, DynamicsModel)
    assert (model.in_dim, model.out_dim) == (IN, OUT)


def test_predict_shapes_dtype_and_determinism(model):
    x = torch.randn(3 * 10, IN)
    idx = model.sample_index(3, 10, torch.Generator().manual_seed(0))
    idx_again = model.sample_index(3, 10, torch.Generator().manual_seed(0))
    mean, logvar = model.predict(x, idx)
    assert mean.shape == logvar.shape == (30, OUT)
    assert mean.dtype == logvar.dtype == torch.float32
    assert bool(torch.isfinite(mean).all() and torch.isfinite(logvar).all())
    mean2, logvar2 = model.predict(x, idx_again)
    torch.testing.assert_close(mean, mean2)
    torch.testing.assert_close(logvar, logvar2)


def test_indices_change_the_mean_at_one_input(model):
    """Same input, different epistemic indices -> different means (the model is an ENN)."""
    x = torch.randn(1, IN).expand(10, -1).contiguous()
    idx = model.sample_index(1, 10, torch.Generator().manual_seed(1))
    mean, _ = model.predict(x, idx)
    assert float(mean.std(0).max()) > 1e-4


def test_predict_all_and_expectation_shapes(model):
    x = torch.randn(7, IN)
    mean, logvar = model.predict_all(x, 5, torch.Generator().manual_seed(0))
    assert mean.shape == logvar.shape == (5, 7, OUT)
    emean, elogvar = model.predict_expectation(x)
    assert emean.shape == elogvar.shape == (7, OUT)


def test_predict_with_all_equals_predict_and_predict_all(model):
    """The bonus's one-pass call gives what the two separate calls give."""
    model.fit(*_data(), torch.Generator().manual_seed(0))
    x = torch.randn(20, IN)
    idx = model.sample_index(2, 10, torch.Generator().manual_seed(1))
    mean, logvar, all_mean, all_logvar = model.predict_with_all(
        x, idx, 5, torch.Generator().manual_seed(2))
    ref_mean, ref_logvar = model.predict(x, idx)
    ref_all_mean, ref_all_logvar = model.predict_all(x, 5, torch.Generator().manual_seed(2))
    assert all_mean.shape == all_logvar.shape == ref_all_mean.shape
    for got, ref in [(mean, ref_mean), (logvar, ref_logvar), (all_mean, ref_all_mean),
                     (all_logvar, ref_all_logvar)]:
        torch.testing.assert_close(got, ref, rtol=1e-5, atol=1e-5)


def test_fit_reduces_loss_and_reports(model):
    x, y = _data()
    g = torch.Generator().manual_seed(0)
    first = model.fit(x, y, g)
    assert isinstance(first, FitReport)
    assert first.epochs == 3 and first.seconds > 0 and first.holdout_mse is None
    for _ in range(6):
        last = model.fit(x, y, g)
    assert math.isfinite(last.train_loss) and last.train_loss < first.train_loss
    xt, yt = _data(200, seed=1)
    mean, _ = model.predict_expectation(xt)
    assert float(((mean - yt) ** 2).mean()) < 0.5 * float(yt.var(0).mean())


def test_same_generator_same_fit(model):
    x, y = _data()
    a, b = make(NAMES[type(model)]), make(NAMES[type(model)])
    ra = a.fit(x, y, torch.Generator().manual_seed(5))
    rb = b.fit(x, y, torch.Generator().manual_seed(5))
    assert ra.train_loss == rb.train_loss


@pytest.mark.parametrize("propagation", PROPAGATIONS)
def test_planner_runs_unchanged_on_the_model(model, propagation):
    task = make_task("cartpole")
    assert (task.model_in_dim, task.model_out_dim) == (IN, OUT)
    cfg = PlannerConfig(horizon=4, num_particles=5, propagation=propagation,
                        cem=CEMConfig(population=10, elite_fraction=0.3, iterations=2))
    planner = MPCPlanner(task, model, cfg, torch.Generator().manual_seed(0))
    a = planner.act(np.zeros(4, dtype=np.float32))
    assert a.shape == (1,) and -3.0 <= float(a[0]) <= 3.0
