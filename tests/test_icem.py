"""iCEM: coloured noise with the asked spectrum, plain CEM when its fields are off, decaying
population, kept elites, and a planner that uses them."""
import math

import numpy as np
import pytest
import torch

from pets_torch.cem import (CEMConfig, colored_noise, plan_actions, shift_kept,
                            with_optimizer)


def _quadratic(target: torch.Tensor):
    return lambda a: ((a - target) ** 2).sum(dim=(1, 2))


@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0, 3.0])
def test_colored_noise_power_spectrum_has_the_asked_slope(beta):
    noise = colored_noise(4000, 64, 2, beta, torch.Generator().manual_seed(0), torch.device("cpu"))
    assert noise.shape == (4000, 64, 2)
    power = (torch.fft.rfft(noise.transpose(1, 2)).abs() ** 2).mean(dim=(0, 1))
    f = torch.fft.rfftfreq(64)[1:]
    slope = np.polyfit(np.log(f.numpy()), np.log(power[1:].numpy()), 1)[0]
    assert slope == pytest.approx(-beta, abs=0.05)
    # unit variance per entry, whatever the colour
    assert float(noise.var()) == pytest.approx(1.0, abs=0.03)


def test_smooth_noise_is_smoother_than_white():
    g = torch.Generator().manual_seed(1)
    white = colored_noise(2000, 30, 1, 0.0, g, torch.device("cpu"))
    brown = colored_noise(2000, 30, 1, 2.0, g, torch.device("cpu"))
    step = lambda n: float((n[:, 1:] - n[:, :-1]).pow(2).mean())  # noqa: E731
    assert step(brown) < 0.3 * step(white)


def test_icem_with_its_fields_off_is_exactly_cem():
    target = torch.tensor([[0.5, -1.0], [1.5, 0.2], [-0.3, 0.9]])
    low, high = torch.tensor([-2.0, -2.0]), torch.tensor([2.0, 2.0])
    cem = CEMConfig(population=100, elites=10, iterations=4)
    off = CEMConfig(population=100, elites=10, iterations=4, noise_beta=0.0,
                    population_decay=1.0, keep_elites=0.0)
    assert off.optimizer == "cem"
    runs = [plan_actions(_quadratic(target), torch.zeros(3, 2), low, high, cfg,
                         torch.Generator().manual_seed(5)) for cfg in (cem, off)]
    torch.testing.assert_close(runs[0].mean, runs[1].mean, rtol=0, atol=0)
    assert runs[0].kept.shape == (0, 3, 2)


def test_population_decays_to_twice_the_elites_and_kept_elites_join():
    cfg = CEMConfig(population=200, elites=20, iterations=5, population_decay=1.3,
                    keep_elites=0.3, noise_beta=2.0, min_variance=0.0)
    assert cfg.optimizer == "icem"
    assert [cfg.population_at(i) for i in range(5)] == [200, 153, 118, 91, 70]
    assert CEMConfig(population=100, elites=40, population_decay=2.0).population_at(3) == 80
    sizes = []

    def cost(a):
        sizes.append(a.shape[0])
        return (a**2).sum(dim=(1, 2))

    low, high = torch.tensor([-1.0]), torch.tensor([1.0])
    carried = torch.zeros(cfg.kept_count(), 6, 1)
    out = plan_actions(cost, torch.zeros(6, 1), low, high, cfg, torch.Generator().manual_seed(0),
                       carried)
    k = cfg.kept_count()
    assert k == 6
    assert sizes == [200 + k, 153 + k, 118 + k, 91 + k, 70 + k]
    assert sum(sizes) == cfg.samples_per_plan()
    assert out.kept.shape == (k, 6, 1)
    # kept elites are the best candidates: their cost is no worse than the mean's
    assert float(cost(out.kept).max()) <= float(cost(out.mean[None])) + 1e-6


def test_execute_best_returns_the_lowest_cost_sequence_seen():
    target = torch.tensor([[0.7], [-0.4]])
    cfg = with_optimizer(CEMConfig(population=64, elites=8, iterations=3), "icem")
    cfg = CEMConfig(**{**cfg.__dict__, "execute_best": True})
    seen = []

    def cost(a):
        c = _quadratic(target)(a)
        seen.append((a, c))
        return c

    out = plan_actions(cost, torch.zeros(2, 1), torch.tensor([-1.0]), torch.tensor([1.0]), cfg,
                       torch.Generator().manual_seed(2))
    best_cost = min(float(c.min()) for _, c in seen)
    assert float(_quadratic(target)(out.best[None])) == pytest.approx(best_cost)
    assert out.action_sequence(cfg) is out.best


def test_icem_finds_the_optimum_with_fewer_samples():
    target = torch.tensor([[0.5, -1.0], [1.5, 0.2], [-0.3, 0.9]])
    low, high = torch.tensor([-2.0, -2.0]), torch.tensor([2.0, 2.0])
    cfg = with_optimizer(CEMConfig(population=100, elites=10, iterations=30,
                                   min_variance=1e-6), "icem")
    out = plan_actions(_quadratic(target), torch.zeros(3, 2), low, high, cfg,
                       torch.Generator().manual_seed(0))
    torch.testing.assert_close(out.mean, target, atol=0.05, rtol=0)


def test_shift_kept_advances_and_resamples_inside_the_bounds():
    kept = torch.arange(2 * 5 * 1, dtype=torch.float32).view(2, 5, 1) / 10
    low, high = torch.tensor([-0.5]), torch.tensor([0.5])
    out = shift_kept(kept, 2, low, high, torch.Generator().manual_seed(0))
    torch.testing.assert_close(out[:, :3], kept[:, 2:])
    assert out.shape == kept.shape
    assert bool(((out[:, 3:] >= -0.5) & (out[:, 3:] <= 0.5)).all())


def test_bad_icem_values_are_rejected():
    with pytest.raises(ValueError, match="population_decay"):
        CEMConfig(population_decay=0.5)
    with pytest.raises(ValueError, match="keep_elites"):
        CEMConfig(keep_elites=1.5)
    with pytest.raises(ValueError, match="optimizer 'mppi'"):
        with_optimizer(CEMConfig(), "mppi")
    assert math.isclose(with_optimizer(CEMConfig(), "icem").noise_beta, 2.0)
