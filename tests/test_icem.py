"""iCEM: coloured noise with the asked spectrum, plain CEM when its fields are off, decaying
population, kept elites, and a planner that uses them."""
import math

import numpy as np
import pytest
import torch

from pets_torch.cem import (
    CEMConfig,
    colored_noise,
    plan_actions,
    shift_kept,
    truncated_colored_noise,
    with_optimizer,
)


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
    cem = CEMConfig(population=100, iterations=4)
    off = CEMConfig(population=100, iterations=4, noise_beta=0.0,
                    population_decay=1.0, keep_elites=0.0)
    assert off.optimizer == "cem"
    runs = [plan_actions(_quadratic(target), torch.zeros(3, 2), low, high, cfg,
                         torch.Generator().manual_seed(5)) for cfg in (cem, off)]
    torch.testing.assert_close(runs[0].mean, runs[1].mean, rtol=0, atol=0)
    assert runs[0].kept.shape == (0, 3, 2)


def test_population_decays_to_twice_the_elites_and_kept_elites_join():
    cfg = CEMConfig(population=200, iterations=5, population_decay=1.3,
                    keep_elites=0.3, noise_beta=2.0, min_variance=0.0)
    assert cfg.optimizer == "icem"
    assert [cfg.population_at(i) for i in range(5)] == [200, 153, 118, 91, 70]
    assert CEMConfig(population=100, elite_fraction=0.4, population_decay=2.0).population_at(3) == 80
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
    cfg = with_optimizer(CEMConfig(population=64, elite_fraction=0.125, iterations=3), "icem")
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
    cfg = with_optimizer(CEMConfig(population=100, iterations=30,
                                   min_variance=1e-6), "icem")
    out = plan_actions(_quadratic(target), torch.zeros(3, 2), low, high, cfg,
                       torch.Generator().manual_seed(0))
    torch.testing.assert_close(out.mean, target, atol=0.05, rtol=0)


def test_shift_kept_advances_and_draws_the_freed_steps_from_the_next_plan():
    """The freed steps come from the next plan's distribution at its tail (mean, capped initial
    std, truncated at 2 std), not uniformly over the box."""
    k = 20000
    kept = torch.arange(k * 5, dtype=torch.float32).view(k, 5, 1) / (10 * k)
    low, high = torch.tensor([-1.0]), torch.tensor([1.0])
    next_mean = torch.tensor([[0.0], [0.0], [0.0], [0.3], [-0.2]])
    out = shift_kept(kept, 2, next_mean, low, high, torch.Generator().manual_seed(0))
    assert out.shape == kept.shape
    torch.testing.assert_close(out[:, :3], kept[:, 2:])
    # std: min(|mean - bound| / 2, (high - low) / 4) = 0.35 at 0.3 and 0.4 at -0.2; a 2-std
    # truncated normal has std 0.880 of that and its mean at the centre.
    for step, mu, std in ((3, 0.3, 0.35), (4, -0.2, 0.4)):
        tail = out[:, step, 0]
        assert float(tail.mean()) == pytest.approx(mu, abs=0.01)
        assert float(tail.std()) == pytest.approx(0.880 * std, rel=0.03)
        assert float((tail - mu).abs().max()) <= 2 * std + 1e-6
    # (uniform over the box: mean 0, std 0.577, and values past -0.2 + 0.8 = 0.6 at step 4)


def test_shift_kept_tail_is_coloured_like_the_samples():
    kept = torch.zeros(4000, 20, 1)
    mean = torch.zeros(20, 1)
    low, high = torch.tensor([-2.0]), torch.tensor([2.0])
    g = torch.Generator().manual_seed(3)
    step = lambda n: float((n[:, 1:] - n[:, :-1]).pow(2).mean())  # noqa: E731
    white = shift_kept(kept, 10, mean, low, high, g, 0.0)[:, 10:]
    brown = shift_kept(kept, 10, mean, low, high, g, 2.0)[:, 10:]
    assert step(brown) < 0.5 * step(white)  # 0.36 at this length


def _first_samples(beta: float, population: int = 20000, horizon: int = 25) -> torch.Tensor:
    """The first iteration's candidates of a plan at mean 0 in [-2, 2] (std 1): its raw noise."""
    seen = []

    def cost(a):
        seen.append(a.clone())
        return (a**2).sum(dim=(1, 2))

    cfg = CEMConfig(population=population, elite_fraction=10 / population, iterations=1, noise_beta=beta)
    plan_actions(cost, torch.zeros(horizon, 1), torch.tensor([-2.0]), torch.tensor([2.0]), cfg,
                 torch.Generator().manual_seed(4))
    return seen[0]


def test_near_white_coloured_noise_samples_like_cem():
    """beta -> 0 gives CEM's sampler: a normal truncated at 2 std (variance 0.774, nothing on the
    edge), where clipping would give variance 0.92 with 4.6% of entries on the edge."""
    white, near = _first_samples(0.0), _first_samples(1e-6)
    for noise in (white, near):
        assert float(noise.abs().max()) <= 2.0
        assert float((noise.abs() > 2 - 1e-4).float().mean()) < 1e-4
        assert float(noise.var()) == pytest.approx(0.774, abs=0.01)
        assert float(noise.mean()) == pytest.approx(0.0, abs=0.01)
    # the same shape of distribution: matching quantiles
    q = torch.tensor([0.05, 0.25, 0.5, 0.75, 0.95])
    torch.testing.assert_close(torch.quantile(near.flatten(), q),
                               torch.quantile(white.flatten(), q), atol=0.02, rtol=0)


@pytest.mark.parametrize("beta", [1.0, 2.0])
def test_truncated_coloured_noise_keeps_its_colour(beta):
    noise = truncated_colored_noise(4000, 32, 2, beta, torch.Generator().manual_seed(0),
                                    torch.device("cpu"))
    assert noise.shape == (4000, 32, 2) and float(noise.abs().max()) <= 2.0
    power = (torch.fft.rfft(noise.transpose(1, 2)).abs() ** 2).mean(dim=(0, 1))
    f = torch.fft.rfftfreq(32)[1:]
    slope = np.polyfit(np.log(f.numpy()), np.log(power[1:].numpy()), 1)[0]
    # Conditioning rejects the sequences with the largest slow excursions, so the slope comes out
    # a little flatter (-0.81 for beta 1, -1.83 for beta 2 at this horizon); white would be 0.
    assert slope == pytest.approx(-beta, abs=0.25)
    # conditioning on staying inside shrinks the variance below the white 0.774
    assert 0.55 < float(noise.var()) < 0.774


def test_bad_icem_values_are_rejected():
    with pytest.raises(ValueError, match="population_decay"):
        CEMConfig(population_decay=0.5)
    with pytest.raises(ValueError, match="keep_elites"):
        CEMConfig(keep_elites=1.5)
    with pytest.raises(ValueError, match="optimizer 'mppi'"):
        with_optimizer(CEMConfig(), "mppi")
    assert math.isclose(with_optimizer(CEMConfig(), "icem").noise_beta, 2.0)


def test_init_std_scale_narrows_the_first_samples_and_the_freed_steps():
    seen = []

    def cost(a):
        seen.append(a.clone())
        return (a**2).sum(dim=(1, 2))

    low, high = torch.tensor([-2.0]), torch.tensor([2.0])
    cfg = CEMConfig(population=20000, elite_fraction=0.0005, iterations=1, init_std_scale=0.5)
    plan_actions(cost, torch.zeros(5, 1), low, high, cfg, torch.Generator().manual_seed(0))
    assert float(seen[0].std()) == pytest.approx(0.5 * 0.880, rel=0.02)
    assert float(seen[0].abs().max()) <= 1.0
    tail = shift_kept(torch.zeros(20000, 5, 1), 1, torch.zeros(5, 1), low, high,
                      torch.Generator().manual_seed(1), init_std_scale=0.5)[:, -1]
    assert float(tail.std()) == pytest.approx(0.5 * 0.880, rel=0.03)
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match=rf"init_std_scale={bad} must be > 0"):
            CEMConfig(init_std_scale=bad)
