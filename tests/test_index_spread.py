"""The plan score over the epistemic indices (docs/design.md section 11.5): its formula on fixed
numbers, the index groups of every model, PETS's score at weight 0, and the command line."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import torch
from torch import Tensor

import pets_torch.mpc as mpc
from bridge import EpinetDynamics, EpinetEnsemble
from epinet_jax import EpinetConfig
from pets_torch.cem import CEMConfig, worst_if_not_finite
from pets_torch.dynamics import DynamicsModel
from pets_torch.ensemble import EnsembleConfig, ProbabilisticEnsemble
from pets_torch.loop import Hooks, Streams, run_pets
from pets_torch.mpc import MPCPlanner, PlannerConfig, index_spread_score, rollout_returns
from pets_torch.tasks import make_task
from runs.launch import runner
from runs.launch.launchers import LAUNCHERS
from runs.launch.settings import first_difference, resolve
from runs.rundir import upgrade_config
from usage import usage_error

C, P, H = 6, 10, 4


def test_score_is_the_mean_over_indices_plus_weight_times_their_std() -> None:
    # candidate 0: index means 2 and 6 (mean 4, std 2); candidate 1: 1 and 1, so std 0
    index_returns = torch.tensor([[2.0, 6.0], [1.0, 1.0]])
    assert index_spread_score(index_returns, -0.5).tolist() == [3.0, 1.0]
    assert index_spread_score(index_returns, 1.5).tolist() == [7.0, 1.0]
    assert index_spread_score(index_returns, 0.0).tolist() == [4.0, 1.0]
    # three indices: mean 2, population std sqrt(2/3)
    torch.testing.assert_close(index_spread_score(torch.tensor([[1.0, 2.0, 3.0]]), -1.0),
                               torch.tensor([2.0 - (2.0 / 3.0) ** 0.5], dtype=torch.float64))
    assert index_spread_score(torch.tensor([[6.0]]), 3.0).tolist() == [6.0]  # one index
    for bad in (float("nan"), float("inf"), float("-inf")):
        broken = index_returns.clone()
        broken[1, 0] = bad
        assert index_spread_score(broken, -0.5).tolist() == [3.0, float("-inf")]


def test_a_negative_weight_prefers_the_plan_the_indices_agree_on(monkeypatch) -> None:
    """Equal means, unequal spreads: the planner's cost ranks the calm plan first under a
    negative weight, the spread one under a positive weight, neither under PETS's mean."""
    calm = torch.ones(10)  # five members, two particles each
    spread = torch.tensor([0.0, 0.0, 2.0, 2.0, 0.0, 0.0, 2.0, 2.0, 1.0, 1.0])
    particles = torch.stack([calm, spread])  # [C=2, P=10], member p // 2

    def fixed(*args: Any, by_index: bool = False, **kwargs: Any) -> Tensor:
        return particles.view(2, 5, 2).double().mean(-1) if by_index else particles

    monkeypatch.setattr(mpc, "rollout_returns", fixed)
    task = make_task("cartpole")
    model = _model("ensemble", task)
    obs, actions = torch.zeros(task.obs_dim), torch.zeros(2, H, task.act_dim)
    costs = {w: MPCPlanner(task, model, PlannerConfig(num_particles=10, horizon=H,
                                                     index_spread_weight=w),
                           torch.Generator()).cost(obs, actions).tolist()
             for w in (-1.0, 0.0, 1.0)}
    assert costs[0.0] == [-1.0, -1.0]
    assert costs[-1.0][0] < costs[-1.0][1] and costs[1.0][0] > costs[1.0][1]
    std = 0.8 ** 0.5  # of the member means (0, 2, 0, 2, 1): four 1 from their mean, one 0
    assert costs[-1.0] == pytest.approx([-1.0, -1.0 + std])
    assert costs[1.0] == pytest.approx([-1.0, -1.0 - std])


def _model(name: str, task: Any) -> DynamicsModel:
    """A small untrained model of each kind, sized for ``task``."""
    i, o = task.model_in_dim, task.model_out_dim
    if name == "ensemble":
        return ProbabilisticEnsemble(i, o, EnsembleConfig(hidden=(16,), weight_decays=(0.0, 0.0)),
                                     torch.Generator().manual_seed(0))
    config = EpinetConfig(hidden=(16,), weight_decays=(0.0, 0.0), epinet_hidden=(8,))
    if name == "epinets":
        return EpinetEnsemble(i, o, replace(config, num_bases=5), seed=0)
    return EpinetDynamics(i, o, config, seed=0)


class _Drawn:
    """Wraps a model and keeps the index its last ``sample_index`` drew."""

    def __init__(self, model: DynamicsModel) -> None:
        self.model = model
        self.drawn: Any = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.model, name)

    def sample_index(self, num_candidates: int, num_particles: int,
                     generator: torch.Generator) -> Any:
        self.drawn = self.model.sample_index(num_candidates, num_particles, generator)
        return self.drawn


@pytest.mark.parametrize("name, groups", [("ensemble", 5), ("epinets", 5), ("epinet", P)])
def test_returns_by_index_group_the_particles_that_carry_one_index(name: str, groups: int) -> None:
    """``by_index`` only regroups the rollout's returns: ``[c, g]`` is the mean return of
    candidate c's particles whose index is g: the ensemble's member g, the epinets' base g, the
    one epinet's particle g (each its own z)."""
    task = make_task("cartpole")
    spy = _Drawn(_model(name, task))
    actions = torch.rand(C, H, 1, generator=torch.Generator().manual_seed(1)) * 6 - 3
    obs = torch.zeros(task.obs_dim)
    plain = rollout_returns(task, spy, obs, actions, P, "tsinf", torch.Generator().manual_seed(2))
    drawn: Any = spy.drawn
    grouped = rollout_returns(task, spy, obs, actions, P, "tsinf",
                              torch.Generator().manual_seed(2), by_index=True)
    ids, g = spy.model.index_groups(spy.drawn, C, P)
    expected = {"ensemble": lambda: drawn.members, "epinets": lambda: drawn.bases,
                "epinet": lambda: torch.arange(P).repeat(C)}[name]()
    assert g == groups and torch.equal(ids, expected)
    assert grouped.shape == (C, g) and grouped.dtype == torch.float64
    ids = ids.view(C, P)
    for c in range(C):
        assert torch.bincount(ids[c], minlength=g).tolist() == [P // g] * g  # balanced
        for k in range(g):
            torch.testing.assert_close(grouped[c, k], plain[c][ids[c] == k].double().mean())
    assert bool(torch.isfinite(plain).all())


@pytest.mark.parametrize("name", ["ensemble", "epinets", "epinet"])
def test_both_models_plan_with_the_spread_score(name: str) -> None:
    task = make_task("cartpole")
    model = _model(name, task)
    config = PlannerConfig(horizon=H, num_particles=P, index_spread_weight=-1.0,
                           cem=CEMConfig(population=12, elite_fraction=0.25, iterations=2))
    planner = MPCPlanner(task, model, config, torch.Generator().manual_seed(0))
    obs = torch.zeros(task.obs_dim)
    actions = torch.rand(C, H, 1, generator=torch.Generator().manual_seed(1)) * 6 - 3
    costs = planner.cost(obs, actions)
    returns = rollout_returns(task, model, obs, actions, P, "tsinf",
                              torch.Generator().manual_seed(0), by_index=True)
    assert torch.equal(costs, (-index_spread_score(returns, -1.0)).float())
    assert planner.act(obs.numpy()).shape == (1,)


def test_weight_zero_is_pets_s_score_on_its_own_code_path(monkeypatch) -> None:
    task = make_task("cartpole")
    model = _model("ensemble", task)
    obs = torch.zeros(task.obs_dim)
    actions = torch.rand(C, H, 1, generator=torch.Generator().manual_seed(1)) * 6 - 3
    monkeypatch.setattr(MPCPlanner, "_spread_cost", lambda *a: pytest.fail("spread path taken"))
    costs = MPCPlanner(task, model, PlannerConfig(horizon=H, num_particles=P),
                       torch.Generator().manual_seed(3)).cost(obs, actions)
    returns = rollout_returns(task, model, obs, actions, P, "tsinf", torch.Generator().manual_seed(3))
    assert torch.equal(costs, worst_if_not_finite(-returns).double().mean(dim=1).float())
    # the score's mean over balanced indices is the mean over particles, up to rounding
    grouped = rollout_returns(task, model, obs, actions, P, "tsinf",
                              torch.Generator().manual_seed(3), by_index=True)
    torch.testing.assert_close(index_spread_score(grouped, 0.0), returns.double().mean(dim=1))


def test_the_planner_refuses_a_weight_it_cannot_apply() -> None:
    for propagation in ("ts1", "expectation"):
        with pytest.raises(ValueError, match="needs propagation tsinf"):
            PlannerConfig(propagation=propagation, index_spread_weight=-1.0)
    with pytest.raises(ValueError, match="needs an index_spread_weight != 0"):
        PlannerConfig(index_spread_in="eval")
    with pytest.raises(ValueError, match="needs an index_spread_weight != 0"):
        PlannerConfig(index_spread_in="train")
    with pytest.raises(ValueError, match="is not one of all, train, eval"):
        PlannerConfig(index_spread_in="test", index_spread_weight=1.0)
    with pytest.raises(ValueError, match="need propagation tsinf"):
        task = make_task("cartpole")
        rollout_returns(task, _model("ensemble", task), torch.zeros(4), torch.zeros(2, H, 1), 1,
                        "expectation", torch.Generator(), by_index=True)
    eval_only = PlannerConfig(index_spread_weight=1.0, index_spread_in="eval")
    assert eval_only.for_training() == PlannerConfig()
    assert PlannerConfig(index_spread_weight=1.0).for_training().index_spread_weight == 1.0
    train_only = PlannerConfig(index_spread_weight=1.0, index_spread_in="train", epistemic_bonus=2.0)
    assert train_only.for_training() == train_only
    assert train_only.for_evaluation() == PlannerConfig()
    assert PlannerConfig(index_spread_weight=-1.0).for_evaluation().index_spread_weight == -1.0


def _tiny_run(planner: PlannerConfig, eval_every: int = 1) -> list[Any]:
    task = replace(make_task("cartpole"), episode_length=12)
    streams = Streams.from_seed(5)
    model = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim,
                                  EnsembleConfig(hidden=(16,), weight_decays=(0.0, 0.0), epochs=2),
                                  streams.init)
    return run_pets(task, model, planner, 2, streams, hooks=Hooks(), eval_every=eval_every)


def test_eval_only_plans_the_evaluation_episodes_alone_with_the_spread(monkeypatch) -> None:
    """``index_spread_in`` ``eval``: the training trials are PETS's, return for return, and only
    the evaluation episodes' plans take the spread path."""
    base = PlannerConfig(horizon=H, num_particles=P, cem=CEMConfig(population=12, elite_fraction=0.25,
                                                                   iterations=2))
    plain = _tiny_run(base)
    calls: list[int] = []
    spread_cost = MPCPlanner._spread_cost

    def counted(self: MPCPlanner, obs: Tensor, actions: Tensor) -> Tensor:
        calls.append(1)
        return spread_cost(self, obs, actions)

    monkeypatch.setattr(MPCPlanner, "_spread_cost", counted)
    eval_only = _tiny_run(replace(base, index_spread_weight=-2.0, index_spread_in="eval"))
    assert [r.ret for r in eval_only] == [r.ret for r in plain]
    evaluated = len(calls)
    assert evaluated > 0
    everywhere = _tiny_run(replace(base, index_spread_weight=-2.0))
    assert len(calls) > 2 * evaluated  # the training episodes' plans too
    assert [r.ret for r in everywhere][1:] != [r.ret for r in plain][1:]
    with pytest.raises(ValueError, match="eval_every=0 runs none"):
        _tiny_run(replace(base, index_spread_weight=-2.0, index_spread_in="eval"), eval_every=0)


def test_train_only_plans_the_training_episodes_alone_with_the_spread() -> None:
    """``index_spread_in`` ``train``: the training episodes are those of the spread everywhere,
    and the evaluation episodes plan with PETS's score (their returns differ from it)."""
    base = PlannerConfig(horizon=H, num_particles=P, cem=CEMConfig(population=12, elite_fraction=0.25,
                                                                   iterations=2))
    everywhere = _tiny_run(replace(base, index_spread_weight=2.0))
    train_only = _tiny_run(replace(base, index_spread_weight=2.0, index_spread_in="train"))
    assert [r.ret for r in train_only] == [r.ret for r in everywhere]
    assert [r.eval_return for r in train_only][1:] != [r.eval_return for r in everywhere][1:]


def test_the_flags_reach_the_planner_the_name_and_config_json() -> None:
    settings = resolve(LAUNCHERS["mountain_car"], ["--index-spread-weight", "-1.5",
                                                   "--index-spread-in", "eval", "--eval-every", "2"])
    planner = settings.preset.planner
    assert (planner.index_spread_weight, planner.index_spread_in) == (-1.5, "eval")
    assert settings.run_name == "mountain_car-ensemble-tsinf-fast-eval2-spread-1.5-spreadineval-s0"
    config = settings.config()
    assert (config["planner"]["index_spread_weight"], config["planner"]["index_spread_in"]) == \
        (-1.5, "eval")
    everywhere = resolve(LAUNCHERS["mountain_car"], ["--index-spread-weight", "2"])
    assert everywhere.preset.planner.index_spread_in == "all"
    assert everywhere.run_name == "mountain_car-ensemble-tsinf-fast-spread2-s0"
    # off, the settings are those of a config.json written before they existed
    today = resolve(LAUNCHERS["mountain_car"], []).config()
    assert resolve(LAUNCHERS["mountain_car"], ["--index-spread-in", "all"]).config() == today
    before = {**today, "planner": {k: v for k, v in today["planner"].items()
                                   if not k.startswith("index_spread")}}
    assert first_difference(upgrade_config(before), today) is None
    assert resolve(LAUNCHERS["mountain_car"], []).run_name == "mountain_car-ensemble-tsinf-fast-s0"


@pytest.mark.parametrize("argv, needle", [
    (["--index-spread-weight", "nan"], "--index-spread-weight"),
    (["--index-spread-weight", "x"], "--index-spread-weight"),
    (["--index-spread-in", "test"], "invalid choice: 'test'"),
    (["--index-spread-in", "train"], "--index-spread-in train needs --index-spread-weight KAPPA != 0"),
    (["--index-spread-weight", "-1", "--propagation", "ts1"],
     "--index-spread-weight -1 needs --propagation tsinf (got ts1)"),
    (["--index-spread-in", "eval", "--eval-every", "1"],
     "--index-spread-in eval needs --index-spread-weight KAPPA != 0"),
    (["--index-spread-weight", "-1", "--index-spread-in", "eval"],
     "--index-spread-in eval needs --eval-every N"),
])
def test_bad_spread_flags_are_one_line_and_exit_2(argv: list[str], needle: str, capsys) -> None:
    line = usage_error(lambda a: resolve(LAUNCHERS["cartpole"], a), argv, capsys)
    assert line.startswith("python -m runs.cartpole: error: ") and needle in line


def test_a_spread_run_resumes_with_its_settings(tmp_path: Path) -> None:
    """The settings go through ``config.json`` and ``--resume`` as they were given."""
    run_dir = runner.main(LAUNCHERS["cartpole"], [
        "--index-spread-weight", "-1", "--trials", "1", "--episode-length", "8",
        "--population", "12", "--particles", "5", "--horizon", "3", "--epochs", "1",
        "--threads", "1", "--no-progress", "--no-tensorboard", "--out", str(tmp_path)])
    assert "spread-1" in run_dir.name
    resumed = resolve(LAUNCHERS["cartpole"], ["--resume", str(run_dir), "--trials", "2"])
    assert resumed.preset.planner.index_spread_weight == -1.0
    assert resumed.run_name == run_dir.name
