"""Trajectory sampling means what it says: TS-inf keeps a particle's member, TS1 reshuffles it."""
import pytest
import torch

from pets_torch.cem import CEMConfig
from pets_torch.ensemble import EnsembleConfig, ProbabilisticEnsemble
from pets_torch.mpc import MPCPlanner, PlannerConfig, rollout_returns
from pets_torch.tasks import make_task

B, P, C, H = 5, 10, 6, 7


class IndexSpy:
    """Wraps a real ensemble and records the member id of every particle at every step, in
    candidate-major order (undoing the planner's member-major ordering under TS-inf)."""

    def __init__(self, model: ProbabilisticEnsemble) -> None:
        self.model, self.members, self.expectation_calls = model, [], 0
        self.order, self.gathers = None, 0

    def __getattr__(self, name):
        return getattr(self.model, name)

    def group(self, index):
        self.order, grouped = self.model.group(index)
        return self.order, grouped

    def predict(self, inputs, index):
        members = index.members
        if self.order is not None:
            members = torch.empty_like(members).index_copy_(0, self.order, members)
        self.members.append(members.clone())
        self.gathers += index.order is not None
        return self.model.predict(inputs, index)

    def predict_expectation(self, inputs):
        self.expectation_calls += 1
        return self.model.predict_expectation(inputs)


def _spy_rollout(propagation: str) -> tuple[IndexSpy, torch.Tensor]:
    task = make_task("cartpole")
    model = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim,
                                  EnsembleConfig(hidden=(16,), weight_decays=(0.0, 0.0)),
                                  torch.Generator().manual_seed(0))
    spy = IndexSpy(model)
    g = torch.Generator().manual_seed(1)
    actions = torch.rand(C, H, 1, generator=g) * 6 - 3
    out = rollout_returns(task, spy, torch.zeros(4), actions, P, propagation, g)
    return spy, out


def _per_candidate_counts(members: torch.Tensor) -> torch.Tensor:
    m = members.view(C, P)
    return torch.stack([torch.bincount(row, minlength=B) for row in m])


def test_tsinf_keeps_each_particle_on_one_member():
    spy, out = _spy_rollout("tsinf")
    assert out.shape == (C, P)
    assert len(spy.members) == H
    for step in spy.members[1:]:
        assert torch.equal(step, spy.members[0])
    assert torch.all(_per_candidate_counts(spy.members[0]) == P // B)
    # ordered member-major once per plan: no step gathers or scatters rows
    assert spy.order is not None and spy.gathers == 0


def test_ts1_redraws_members_but_keeps_them_balanced():
    spy, _ = _spy_rollout("ts1")
    assert len(spy.members) == H
    changed = sum(not torch.equal(a, b) for a, b in zip(spy.members[:-1], spy.members[1:]))
    assert changed == H - 1
    # A particle's member changes over the horizon (not just a relabelling of whole candidates).
    per_particle = torch.stack(spy.members)  # [H, C*P]
    assert bool((per_particle != per_particle[0]).any(dim=0).float().mean() > 0.5)
    for step in spy.members:
        assert torch.all(_per_candidate_counts(step) == P // B)


def test_expectation_uses_one_deterministic_particle():
    spy, out = _spy_rollout("expectation")
    assert out.shape == (C, 1)
    assert spy.expectation_calls == H and spy.members == []
    _, again = _spy_rollout("expectation")
    torch.testing.assert_close(out, again)


def test_ensemble_predict_matches_member_outputs_in_rollout_order():
    """predict(x, index) row n equals member index.members[n] evaluated at x[n]."""
    task = make_task("cartpole")
    model = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim,
                                  EnsembleConfig(hidden=(16,), weight_decays=(0.0, 0.0)))
    idx = model.sample_index(C, P, torch.Generator().manual_seed(0))
    x = torch.randn(C * P, task.model_in_dim)
    mean, logvar = model.predict(x, idx)
    all_mean, all_lv = model.predict_all(x)
    rows = torch.arange(C * P)
    torch.testing.assert_close(mean, all_mean[idx.members, rows])
    torch.testing.assert_close(logvar, all_lv[idx.members, rows])


def test_planner_returns_bounded_action_and_shifts_plan():
    task = make_task("cartpole")
    model = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim,
                                  EnsembleConfig(hidden=(16,), weight_decays=(0.0, 0.0)))
    cfg = PlannerConfig(horizon=5, num_particles=5, cem=CEMConfig(population=20, elite_fraction=0.2))
    planner = MPCPlanner(task, model, cfg, torch.Generator().manual_seed(0))
    a = planner.act(torch.zeros(4).numpy())
    assert a.shape == (1,) and -3 <= float(a[0]) <= 3
    assert planner.plan.shape == (5, 1) and float(planner.plan[-1, 0]) == 0.0


def test_replan_every_executes_the_plan_between_cem_runs():
    task = make_task("cartpole")
    model = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim,
                                  EnsembleConfig(hidden=(16,), weight_decays=(0.0, 0.0)))
    cfg = PlannerConfig(horizon=6, num_particles=5, cem=CEMConfig(population=20, elite_fraction=0.2),
                        replan_every=3)
    planner = MPCPlanner(task, model, cfg, torch.Generator().manual_seed(0))
    cem_runs = []
    cost = planner.cost
    planner.cost = lambda o, a: cem_runs.append(1) or cost(o, a)
    first = planner.act(torch.zeros(4).numpy())
    kept = planner.plan.clone()  # the plan shifted by 3, padded with 3 zeros
    after_first = len(cem_runs)
    executed = [first] + [planner.act(torch.zeros(4).numpy()) for _ in range(2)]
    assert len(cem_runs) == after_first  # steps 2 and 3 replay the plan, no CEM
    assert torch.equal(planner.plan, kept) and torch.all(kept[3:] == 0)
    assert len({float(a[0]) for a in executed}) == 3
    planner.act(torch.zeros(4).numpy())
    assert len(cem_runs) == 2 * after_first  # step 4 replans
    planner.act(torch.zeros(4).numpy())
    planner.reset()  # a new episode drops what is left of the old plan
    planner.act(torch.zeros(4).numpy())
    assert len(cem_runs) == 3 * after_first


def test_replan_every_longer_than_horizon_is_refused():
    with pytest.raises(ValueError, match="replan_every=9"):
        PlannerConfig(horizon=5, replan_every=9)
