"""The learned log-variance bounds stay apart over the repeated fits of a run, in both models.

PETS's soft bounds are two free parameters pulled together by the bound penalty; once they
cross, every predicted log-variance is the lower bound, whatever the input. The data here have
one output whose noise grows with the input and one that is almost deterministic (whose bounds
the penalty closes on).
"""
import numpy as np
import pytest
import torch

from pets_torch.ensemble import EnsembleConfig, ProbabilisticEnsemble
from pets_torch.uncertainty import share_at_bounds

HIDDEN = (32, 32)


def _data(n: int, rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor, np.ndarray]:
    """``x [n, 3]``, ``y [n, 2]`` and the true log-variance of ``y[:, 0]``."""
    x = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
    std0 = 0.02 + 0.3 * np.abs(x[:, 0])
    y = np.stack([np.sin(2 * x[:, 0]) + std0 * rng.standard_normal(n),
                  x[:, 1] * x[:, 2] + 1e-4 * rng.standard_normal(n)], 1).astype(np.float32)
    return torch.from_numpy(x), torch.from_numpy(y), np.log(std0**2)


def _bounds(model) -> tuple[torch.Tensor, torch.Tensor]:
    if isinstance(model, ProbabilisticEnsemble):
        # copies: a later fit updates the parameter in place
        return model.max_logvar.detach().reshape(-1), model.min_logvar.detach().reshape(-1).clone()
    max_lv, min_lv = model.network.logvar_bounds(model.params[0])
    return torch.from_numpy(np.array(max_lv)), torch.from_numpy(np.array(min_lv))


def _model(name: str, steps: int, **changes):
    decays = (1e-4,) * (len(HIDDEN) + 1)
    if name == "ensemble":
        config = EnsembleConfig(num_members=2, hidden=HIDDEN, weight_decays=decays, epochs=100,
                                max_train_steps=steps, **changes)
        return ProbabilisticEnsemble(3, 2, config, torch.Generator().manual_seed(0))
    from bridge import EpinetDynamics
    from epinet_jax import EpinetConfig

    config = EpinetConfig(hidden=HIDDEN, weight_decays=decays, epochs=100, max_train_steps=steps,
                          prior_scale=0.3, **changes)
    return EpinetDynamics(3, 2, config, seed=0)


def _fits(model, fits: int, seed: int = 0):
    """``fits`` fits on the same data, parameters carried over as a run's trials do; the
    bounds after each."""
    x, y, _ = _data(3000, np.random.default_rng(seed))
    gen, bounds = torch.Generator().manual_seed(1), []
    for _ in range(fits):
        model.fit(x, y, gen)
        bounds.append(_bounds(model))
    return bounds


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ensemble", "epinet"])
def test_the_bounds_never_cross_even_under_a_penalty_that_closes_them(name):
    # A penalty 500x the default and a 10x step size cross free bounds in one or two fits
    # (by -23.6 and -17.6 for the ensemble after the first); the gap can shrink (to below
    # float32's resolution at min_logvar), never turn negative.
    model = _model(name, 400, logvar_bound_penalty=1.0, learning_rate=1e-2)
    for fit, (max_lv, min_lv) in enumerate(_fits(model, 3)):
        assert bool((max_lv >= min_lv).all()), f"bounds crossed at fit {fit}: {max_lv - min_lv}"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ensemble", "epinet"])
def test_repeated_fits_keep_the_predicted_variance_input_dependent(name):
    model = _model(name, 600, learning_rate=3e-3)
    max_lv, min_lv = _fits(model, 6)[-1]
    assert bool((max_lv - min_lv > 1.0).all())
    test_x, _, true_logvar = _data(1000, np.random.default_rng(1))
    _, logvar = model.predict_all(test_x, 4, torch.Generator().manual_seed(2))
    logvar = logvar[0]
    # The noisy output's variance follows its input; the near-deterministic one's is not
    # pinned at a bound for every input.
    assert np.corrcoef(logvar[:, 0].numpy(), true_logvar)[0, 1] > 0.8
    assert float(logvar[:, 0].std()) > 0.5
    assert share_at_bounds(logvar[:, :1], max_lv[:1], min_lv[:1]) < 0.2
    assert share_at_bounds(logvar[:, 1:], max_lv[1:], min_lv[1:]) < 0.9


def test_the_bound_penalty_is_the_same_per_network_in_both_models():
    from epinet_jax import EpinetConfig

    ensemble = EnsembleConfig()
    assert ensemble.logvar_bound_penalty == EpinetConfig().logvar_bound_penalty == 0.002
    # PETS's 0.01 on the sum of its 5 members' NLLs.
    assert ensemble.num_members * ensemble.logvar_bound_penalty == pytest.approx(0.01)


def test_an_ensemble_state_with_free_bounds_loads_with_their_gap():
    model = ProbabilisticEnsemble(3, 2, EnsembleConfig(hidden=(8,), weight_decays=(0, 0)))
    state = model.get_state()
    params = dict(state["params"])
    params.pop("raw_logvar_gap")
    params["max_logvar"] = torch.tensor([[[0.5, -1.0]]])
    params["min_logvar"] = torch.tensor([[[-10.0, -3.0]]])
    model.set_state({**state, "params": params})
    max_lv, min_lv = model.logvar_bounds()
    assert torch.allclose(max_lv, torch.tensor([0.5, -1.0]), atol=1e-5)
    assert torch.equal(min_lv, torch.tensor([-10.0, -3.0]))
    params["max_logvar"] = torch.tensor([[[0.5, -4.0]]])  # crossed on the second dimension
    with pytest.raises(ValueError, match="crossed on 1 of 2"):
        model.set_state({**state, "params": params})


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ensemble", "epinet"])
def test_a_floor_keeps_the_gap_open_under_a_penalty_that_closes_it(name):
    # Without the floor these fits close the gap to about 0.04 on both outputs of both models.
    model = _model(name, 300, logvar_bound_penalty=1.0, learning_rate=5e-2, min_logvar_gap=2.0)
    max_lv, min_lv = _bounds(model)
    # the floor moves no bound at initialisation
    assert torch.allclose(max_lv, torch.full_like(max_lv, 0.5), atol=1e-5)
    assert torch.allclose(min_lv, torch.full_like(min_lv, -10.0))
    for fit, (max_lv, min_lv) in enumerate(_fits(model, 2)):
        gap = max_lv - min_lv
        assert bool((gap >= 2.0 - 1e-4).all()), f"gap below the floor at fit {fit}: {gap}"
    assert float(gap.max()) < 2.1  # the penalty still closes the free part


@pytest.mark.parametrize("gap", [-0.5, 10.5, 12.0])
def test_a_floor_outside_the_initial_gap_is_refused_naming_it(gap):
    from epinet_jax import EpinetConfig

    for config in (EnsembleConfig, EpinetConfig):
        with pytest.raises(ValueError, match=rf"min_logvar_gap={gap} must be in \[0, "):
            config(min_logvar_gap=gap)
