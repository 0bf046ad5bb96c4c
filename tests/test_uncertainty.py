"""Uncertainty measures: closed-form JSD bounds bracket Monte Carlo, zero when all agree."""
import math

import pytest
import torch

from pets_torch.uncertainty import aleatoric, epistemic_jsd, epistemic_jsd_monte_carlo


def _gaussians(k=5, n=6, d=3, spread=1.0, seed=0):
    g = torch.Generator().manual_seed(seed)
    mean = spread * torch.randn(k, n, d, generator=g, dtype=torch.float64)
    logvar = 0.5 * torch.randn(k, n, d, generator=g, dtype=torch.float64) - 1.0
    return mean, logvar


def test_zero_when_all_indices_agree():
    mean, logvar = _gaussians()
    same_m, same_lv = mean[:1].expand(5, -1, -1), logvar[:1].expand(5, -1, -1)
    for dist in ("bhattacharyya", "kl"):
        assert torch.equal(epistemic_jsd(same_m, same_lv, dist), torch.zeros(6, dtype=torch.float64))


@pytest.mark.parametrize("spread", [0.05, 0.5, 3.0])
def test_bounds_bracket_monte_carlo(spread):
    mean, logvar = _gaussians(spread=spread)
    lower = epistemic_jsd(mean, logvar, "bhattacharyya")
    upper = epistemic_jsd(mean, logvar, "kl")
    mc = epistemic_jsd_monte_carlo(mean, logvar, 20000, torch.Generator().manual_seed(1))
    tol = 0.02
    assert bool((lower <= mc + tol).all()), (lower, mc)
    assert bool((mc <= upper + tol).all()), (mc, upper)
    assert bool((upper <= math.log(5) + 1e-9).all())


def test_far_apart_components_reach_log_k():
    mean, logvar = _gaussians(spread=100.0)
    torch.testing.assert_close(epistemic_jsd(mean, logvar), torch.full((6,), math.log(5),
                                                                       dtype=torch.float64))


def test_two_equal_variance_gaussians_closed_form():
    """K=2, unit variances, means 0 and delta in 1-D: Bhattacharyya D = delta^2/8."""
    delta = 1.3
    mean = torch.tensor([[[0.0]], [[delta]]], dtype=torch.float64)
    logvar = torch.zeros_like(mean)
    d = delta**2 / 8
    expected = -math.log(0.5 * (1 + math.exp(-d)))
    torch.testing.assert_close(epistemic_jsd(mean, logvar), torch.tensor([expected], dtype=torch.float64))


def test_aleatoric_is_mean_variance():
    logvar = torch.log(torch.tensor([[[1.0, 3.0]], [[2.0, 6.0]]]))
    torch.testing.assert_close(aleatoric(logvar), torch.tensor([3.0]))


def test_bad_distance_name():
    mean, logvar = _gaussians()
    with pytest.raises(ValueError, match="bhattacharyya, kl"):
        epistemic_jsd(mean, logvar, "wasserstein")


@pytest.mark.parametrize("distance", ["bhattacharyya", "kl"])
def test_shared_variance_path_equals_general_one(distance):
    """A logvar broadcast over K (the epinet's) takes the cheap closed form; same value."""
    mean, logvar = _gaussians(k=8, spread=0.7)
    shared = logvar[2].expand(8, -1, -1)
    assert shared.stride(0) == 0
    torch.testing.assert_close(epistemic_jsd(mean, shared, distance),
                               epistemic_jsd(mean, shared.contiguous(), distance))
