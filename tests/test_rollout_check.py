"""Predicted against real rollouts along the planner's elites: exact for the simulator itself,
growing errors for a model fitted on a few transitions, and ``runs.rollouts`` on a tiny run."""
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from pets_torch.buffer import model_data
from pets_torch.cem import CEMConfig, plan_actions
from pets_torch.ensemble import EnsembleConfig, ProbabilisticEnsemble
from pets_torch.mpc import MPCPlanner, PlannerConfig
from pets_torch.rollout_check import (
    check_rollouts,
    compare,
    data_scale,
    decoded_state,
    real_rollouts,
)
from pets_torch.simulator_model import SimulatorModel
from pets_torch.tasks import make_task
from runs import rollouts
from usage import tiny_cartpole_run, usage_error


@pytest.fixture(scope="module")
def cartpole():
    task = make_task("cartpole")
    sim = SimulatorModel(task)
    yield task, sim
    sim.close()


def _random_actions(task, num: int, horizon: int, gen: torch.Generator) -> torch.Tensor:
    low, high = task.action_bounds()
    return low + torch.rand(num, horizon, task.act_dim, generator=gen) * (high - low)


def _start(task, seed: int) -> torch.Tensor:
    env = task.make_env()
    obs, _ = env.reset(seed=seed)
    env.close()
    return torch.as_tensor(obs, dtype=torch.float32)


def test_the_simulator_as_the_model_predicts_the_real_rollout(cartpole):
    task, sim = cartpole
    gen = torch.Generator().manual_seed(0)
    obs, actions = _start(task, 0), _random_actions(task, 3, 8, gen)
    exact = SimulatorModel(task)  # its own env: the prediction shares no state with the real one
    check = check_rollouts(task, exact, sim, obs, actions, torch.ones(task.obs_dim), gen,
                           num_particles=2)
    exact.close()
    assert check.error.shape == check.spread.shape == (3, 8)
    assert float(check.error.max()) < 1e-5  # float32 state accumulated over 8 steps
    assert float(check.spread.abs().max()) == 0.0
    assert check.real.abs().max() > 0.1  # the rollouts went somewhere


def test_a_model_fitted_on_a_few_transitions_errs_more_with_every_step(cartpole):
    task, sim = cartpole
    gen = torch.Generator().manual_seed(1)
    env = task.make_env()
    obs, _ = env.reset(seed=1)
    rows = []
    for a in _random_actions(task, 1, 30, gen)[0]:
        nxt = env.step(a.numpy())[0]
        rows.append((obs, a.numpy(), nxt))
        obs = nxt
    env.close()
    o, a, n = (torch.tensor(np.array([r[i] for r in rows]), dtype=torch.float32) for i in range(3))
    config = EnsembleConfig(hidden=(16, 16), weight_decays=(1e-5,) * 3, epochs=10)
    model = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim, config,
                                  torch.Generator().manual_seed(2))
    model.fit(*model_data(task, o, a, n), gen)
    check = check_rollouts(task, model, sim, o[0], _random_actions(task, 4, 15, gen),
                           data_scale(o), gen, num_particles=5)
    err = check.error_by_step
    assert float(err[0]) > 0 and float(err[-1]) > 2 * float(err[0])
    assert float(check.spread.min()) > 0  # five members that disagree
    assert math.isfinite(check.correlation) and check.step_correlation.shape == (15,)


def test_errors_and_spreads_are_in_units_of_the_scale():
    real = torch.zeros(1, 2, 3, dtype=torch.float64)
    mean = torch.tensor([4.0, 100.0, 3.0], dtype=torch.float64).expand(1, 2, 3)
    std = torch.tensor([2.0, 5.0, 0.0], dtype=torch.float64).expand(1, 2, 3)
    check = compare(mean, std, real, torch.tensor([2.0, 0.0, 1.0]), 4, False)
    # dim 1 (scale 0) is left out; rms of (2, 3) and of (1, 0)
    assert check.error_by_step.tolist() == pytest.approx([math.sqrt(6.5)] * 2)
    assert check.spread_by_step.tolist() == pytest.approx([math.sqrt(0.5)] * 2)
    assert check.ratio_by_step.tolist() == pytest.approx([math.sqrt(13)] * 2)
    assert math.isnan(check.correlation)  # constant: nothing to correlate
    assert data_scale(torch.tensor([[1.0, 5.0], [3.0, 5.0]])).tolist() == [1.0, 0.0]


def test_the_plan_reports_its_final_elites():
    gen = torch.Generator().manual_seed(3)
    target = torch.linspace(-0.5, 0.5, 6).view(3, 2)
    config = CEMConfig(population=30, elite_fraction=0.17, iterations=3)

    def cost(a):
        return ((a - target) ** 2).sum((1, 2))

    low, high = -torch.ones(2), torch.ones(2)
    result = plan_actions(cost, torch.zeros(3, 2), low, high, config, gen)
    assert result.elites.shape == (5, 3, 2)
    assert torch.equal(result.elite_costs, cost(result.elites))
    again = plan_actions(cost, torch.zeros(3, 2), low, high, config,
                         torch.Generator().manual_seed(3))
    assert torch.equal(again.mean, result.mean) and torch.equal(again.elites, result.elites)


def test_the_planner_keeps_its_last_plan(cartpole):
    task, sim = cartpole
    planner = MPCPlanner(task, SimulatorModel(task), PlannerConfig(
        horizon=3, num_particles=1, cem=CEMConfig(population=6, elite_fraction=0.5, iterations=2)),
        torch.Generator().manual_seed(4))
    assert planner.last_plan is None
    action = planner.act(_start(task, 4).numpy())
    assert planner.last_plan.elites.shape == (3, 3, task.act_dim)
    assert torch.equal(torch.as_tensor(action), planner.last_plan.mean[0])
    planner.reset()
    assert planner.last_plan is None


def test_real_rollouts_restart_every_sequence_from_the_same_state(cartpole):
    task, sim = cartpole
    gen = torch.Generator().manual_seed(5)
    one = _random_actions(task, 1, 6, gen)
    start = decoded_state(sim, _start(task, 5))
    both = real_rollouts(sim, torch.cat([one, one]), start)
    assert torch.equal(both[0], both[1])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return tiny_cartpole_run(tmp_path_factory.mktemp("runs"), 1, 20)


def test_the_command_line_prints_tables_and_writes_its_files(run_dir, tmp_path, capsys):
    out = tmp_path / "check"
    results = rollouts.main([str(run_dir), "--trial", "1", "--states", "2", "--steps", "1,5,9",
                             "--threads", "1", "--out", str(out)])
    text = capsys.readouterr().out
    assert [r.step for r in results] == [0, 19]
    assert text.count("| step | error | spread | error / spread | correlation |") == 2
    assert "| 1 |" in text and "| 5 |" in text and "| 9 |" not in text  # the horizon is 5
    data = json.loads((out / "rollouts.json").read_text())
    assert [s["step"] for s in data["states"]] == [0, 19]
    assert len(data["states"][0]["error_by_step"]) == 5
    assert all(e > 0 for s in data["states"] for e in s["error_by_step"])
    assert (out / "rollouts.md").read_text().strip() in text
    assert (out / "rollouts.png").stat().st_size > 0


@pytest.mark.parametrize("args, needle", [
    (["--trial", "2"], "has the episodes of trials 1..1"),
    (["--trial", "0"], "0 must be >= 1"),
    (["--trial", "1", "--steps", "x"], "not a comma-separated list"),
])
def test_bad_input_is_one_line_and_exit_2(run_dir, args, needle, capsys):
    assert needle in usage_error(rollouts.main, [str(run_dir), *args], capsys)


def test_a_directory_that_is_not_a_run_is_one_line_and_exit_2(tmp_path, capsys):
    assert "not a run directory" in usage_error(rollouts.main, [str(tmp_path), "--trial", "1"],
                                                capsys)
