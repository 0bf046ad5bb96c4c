"""CEM finds known optima and respects bounds; NaN costs rank worst; a config and its saved
JSON name one optimiser."""
import pytest
import torch

from pets_torch.cem import CEMConfig, cem_optimize, truncated_normal
from runs.launch.run_names import optimizer_of


def test_finds_quadratic_optimum():
    target = torch.tensor([[0.5, -1.0], [1.5, 0.2], [-0.3, 0.9]])
    cost = lambda a: ((a - target) ** 2).sum(dim=(1, 2))  # noqa: E731
    low, high = torch.tensor([-2.0, -2.0]), torch.tensor([2.0, 2.0])
    cfg = CEMConfig(population=300, iterations=30, alpha=0.1, min_variance=1e-6)
    best = cem_optimize(cost, torch.zeros(3, 2), low, high, cfg, torch.Generator().manual_seed(0))
    torch.testing.assert_close(best, target, atol=0.05, rtol=0)


def test_optimum_on_the_bound_stays_inside():
    cost = lambda a: -a.sum(dim=(1, 2))  # noqa: E731  best at the upper bound
    low, high = torch.tensor([-1.0]), torch.tensor([1.0])
    cfg = CEMConfig(population=200, iterations=20)
    best = cem_optimize(cost, torch.zeros(4, 1), low, high, cfg, torch.Generator().manual_seed(0))
    assert float(best.max()) <= 1.0 and float(best.min()) > 0.8


def test_nan_costs_are_worst():
    # The half-space a > 0 returns NaN; a NaN-ranked-as-good bug would drive the mean positive.
    def cost(a):
        c = (a[:, 0, 0] - 0.5) ** 2
        return torch.where(a[:, 0, 0] > 0, torch.full_like(c, float("nan")), c)

    low, high = torch.tensor([-1.0]), torch.tensor([1.0])
    cfg = CEMConfig(population=200, iterations=10)
    best = cem_optimize(cost, torch.zeros(1, 1), low, high, cfg, torch.Generator().manual_seed(0))
    assert float(best) <= 0.0


def test_truncated_normal_is_truncated_and_seeded():
    a = truncated_normal((10000,), torch.Generator().manual_seed(1), torch.device("cpu"))
    b = truncated_normal((10000,), torch.Generator().manual_seed(1), torch.device("cpu"))
    assert float(a.abs().max()) <= 2.0
    torch.testing.assert_close(a, b)
    assert 0.85 < float(a.std()) < 0.9  # std of N(0,1) truncated at 2 is 0.880


def test_minus_inf_costs_are_worst_too():
    # A -inf cost (a diverged rollout) on the half-space a > 0: if it ranked as the most negative
    # float, the mean would be driven positive.
    def cost(a):
        c = (a[:, 0, 0] - 0.5) ** 2
        return torch.where(a[:, 0, 0] > 0, torch.full_like(c, float("-inf")), c)

    low, high = torch.tensor([-1.0]), torch.tensor([1.0])
    cfg = CEMConfig(population=200, iterations=10)
    best = cem_optimize(cost, torch.zeros(1, 1), low, high, cfg, torch.Generator().manual_seed(0))
    assert float(best) <= 0.0


def test_planner_cost_ranks_every_non_finite_particle_worst(monkeypatch):
    """One NaN, +inf or -inf particle makes its candidate the worst, before the particle mean;
    large finite returns do not overflow the mean."""
    import pets_torch.mpc as mpc
    from pets_torch.tasks import make_task

    returns = torch.tensor([
        [1.0, 2.0],                      # 0: cost -1.5
        [float("nan"), 5.0],             # 1: worst
        [float("inf"), 5.0],             # 2: worst (a +inf return is a diverged rollout)
        [float("-inf"), 5.0],            # 3: worst
        [3e38, 3e38],                    # 4: cost -3e38, best (a float32 sum would overflow)
        [3.0, 3.0],                      # 5: cost -3
    ])
    monkeypatch.setattr(mpc, "rollout_returns", lambda *args, **kwargs: returns)
    planner = mpc.MPCPlanner.__new__(mpc.MPCPlanner)
    planner.task, planner.model, planner.generator = make_task("cartpole"), None, None
    planner.value = None  # no terminal value: plain PETS
    planner.config = mpc.PlannerConfig(horizon=2, num_particles=2)
    costs = planner.cost(torch.zeros(4), torch.zeros(6, 2, 1))
    assert costs.shape == (6,) and costs.dtype == torch.float32
    assert torch.equal(costs[[1, 2, 3]], torch.full((3,), float("inf")))
    torch.testing.assert_close(costs[[0, 4, 5]], torch.tensor([-1.5, -3e38, -3.0]))
    assert torch.argsort(costs, stable=True).tolist() == [4, 5, 0, 1, 2, 3]


OPTIMIZER_CASES = [
    ({}, "cem"),
    ({"noise_beta": 0.0, "population_decay": 1.0, "keep_elites": 0.0, "execute_best": False}, "cem"),
    ({"noise_beta": 0, "population_decay": 1, "keep_elites": 0}, "cem"),  # JSON's integers
    ({"noise_beta": 2.0}, "icem"),
    ({"population_decay": 1.3}, "icem"),
    ({"keep_elites": 0.3}, "icem"),
    ({"execute_best": True}, "icem"),
    ({"noise_beta": 2.0, "population_decay": 1.3, "keep_elites": 0.3}, "icem"),
]


@pytest.mark.parametrize("fields, name", OPTIMIZER_CASES)
def test_a_config_and_its_saved_json_name_the_same_optimizer(fields, name):
    assert CEMConfig(**fields).optimizer == name
    assert optimizer_of({"population": 200, "elite_fraction": 0.1, **fields}) == name
