"""The terminal value (docs/design.md section 11.1) and the variance bonus (11.2): their targets,
the planner's use of them, and the command line that sets them, on fixed numbers."""
from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest
import torch
from torch import Tensor

from pets_torch.cem import CEMConfig
from pets_torch.ensemble import EnsembleConfig, ProbabilisticEnsemble
from pets_torch.loop import Hooks, Streams, run_pets
from pets_torch.mpc import MPCPlanner, PlannerConfig, rollout_returns
from pets_torch.tasks import make_task
from pets_torch.uncertainty import total_variance
from pets_torch.value import TerminalValue, ValueConfig, episode_continues, lambda_returns
from runs.launch.launchers import LAUNCHERS
from runs.launch.settings import first_difference, resolve

# Two episodes in buffer order: transitions 0-2 end in a truncation, 3-4 in a termination.
REWARDS = torch.tensor([1.0, 2.0, 3.0, 4.0, 5.0])
NEXT_VALUES = torch.tensor([10.0, 20.0, 30.0, 40.0, 50.0])
TERMINATED = torch.tensor([False, False, False, False, True])
CONTINUES = torch.tensor([True, True, False, True, False])


@pytest.mark.parametrize("lam, expected", [
    # lambda 1: the discounted return, bootstrapped only at the truncation (30 after transition 2)
    (1.0, [6.5, 11.0, 18.0, 6.5, 5.0]),
    # lambda 0: r_i + gamma V(s'_i), none after the termination
    (0.0, [6.0, 12.0, 18.0, 24.0, 5.0]),
    # in between: G_3 = 4 + 0.5 (0.5 * 40 + 0.5 * 5), G_1 = 2 + 0.5 (0.5 * 20 + 0.5 * 18), ...
    (0.5, [6.375, 11.5, 18.0, 15.25, 5.0]),
])
def test_lambda_returns_on_fixed_numbers(lam: float, expected: list[float]) -> None:
    g = lambda_returns(REWARDS, NEXT_VALUES, TERMINATED, CONTINUES, discount=0.5, lam=lam)
    assert g.tolist() == expected


def _mountain_car_chain() -> tuple[Tensor, Tensor, Tensor]:
    """Two steps to the goal, then a reset elsewhere and one step."""
    obs = torch.tensor([[-0.5, 0.0], [-0.25, 0.0625], [-0.375, 0.0]])
    act = torch.tensor([[1.0], [0.5], [0.0]])
    next_obs = torch.tensor([[-0.25, 0.0625], [0.5, 0.125], [-0.375, 0.0]])
    return obs, act, next_obs


def test_episode_boundaries_from_the_buffer() -> None:
    obs, _, next_obs = _mountain_car_chain()
    assert episode_continues(obs, next_obs).tolist() == [True, False, False]


def test_unfitted_value_targets_are_the_known_discounted_return() -> None:
    """V = 0 before the first fit, so lambda = 1 gives the real return-to-go: -0.1 * 1^2, then
    the goal's 100 - 0.1 * 0.5^2 (terminated: nothing after it), then 0 for the lone step."""
    task = make_task("mountain_car")
    value = TerminalValue(task, ValueConfig(discount=0.5, lam=1.0), torch.Generator().manual_seed(0))
    g = value.targets(*_mountain_car_chain())
    torch.testing.assert_close(g, torch.tensor([-0.1 + 0.5 * 99.975, 99.975, 0.0]))


def test_fit_moves_value_toward_the_targets_and_round_trips() -> None:
    task = make_task("mountain_car")
    config = ValueConfig(discount=0.5, lam=1.0, rounds=1, steps_per_round=1500, hidden=(16,))
    value = TerminalValue(task, config, torch.Generator().manual_seed(0))
    chain = _mountain_car_chain()
    assert value(chain[0]).tolist() == [0.0, 0.0, 0.0]
    mse = value.fit(*chain, torch.Generator().manual_seed(1))
    assert mse < 1.0  # the targets' spread is about 45: a fit, not a constant
    copy = TerminalValue(task, config, torch.Generator().manual_seed(5))
    copy.set_state(value.get_state())
    torch.testing.assert_close(copy(chain[0]), value(chain[0]), rtol=0, atol=0)


class _ConstantDelta:
    """A deterministic model whose every prediction is the delta ``(0.25, 0.0625)``."""

    def predict_expectation(self, inputs: Tensor) -> tuple[Tensor, Tensor]:
        delta = torch.tensor([0.25, 0.0625]).expand(inputs.shape[0], -1)
        return delta, torch.zeros_like(delta)


@pytest.mark.parametrize("start, expected", [
    # terminates at step 2 (position 0.5): its 100, and no value after the goal
    ((0.0, 0.0), 100.0),
    # alive after 3 steps at position -0.25: 0.5^3 * V = 0.125 * (10 - 0.25)
    ((-1.0, 0.0), 1.21875),
])
def test_rollout_adds_discounted_value_of_the_last_state(start: tuple[float, float],
                                                         expected: float) -> None:
    task = make_task("mountain_car")
    actions = torch.zeros(2, 3, 1)
    returns = rollout_returns(task, _ConstantDelta(), torch.tensor(start), actions, 1,  # type: ignore[arg-type]
                              "expectation", torch.Generator(),
                              terminal_value=lambda s: 10.0 + s[:, 0], value_discount=0.5)
    assert returns.tolist() == [[expected], [expected]]


def _small_ensemble(task: Any) -> ProbabilisticEnsemble:
    return ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim,
                                 EnsembleConfig(hidden=(16,), weight_decays=(0.0, 0.0)),
                                 torch.Generator().manual_seed(0))


def test_total_variance_on_fixed_numbers() -> None:
    mean = torch.tensor([[[0.0, 1.0]], [[2.0, 1.0]]])  # [K=2, N=1, d=2]
    var = torch.tensor([[[1.0, 4.0]], [[3.0, 4.0]]])
    # dim 0: mean variance 2 + spread of (0, 2) 1 = 3; dim 1: 4 + 0; mean over dims 3.5
    assert total_variance(mean, var.log()).tolist() == pytest.approx([3.5], abs=1e-6)


def test_variance_bonus_adds_beta_times_summed_total_variance() -> None:
    task = make_task("cartpole")
    model = _small_ensemble(task)
    actions = torch.rand(4, 3, 1, generator=torch.Generator().manual_seed(1)) * 6 - 3
    obs = torch.zeros(4)
    plain = rollout_returns(task, model, obs, actions, 5, "expectation", torch.Generator())
    bonus = rollout_returns(task, model, obs, actions, 5, "expectation", torch.Generator(),
                            epistemic_bonus=0.5, bonus_kind="variance")
    state, var_sum = obs.expand(4, -1), torch.zeros(4)
    for t in range(3):
        x = torch.cat([task.obs_preproc(state), actions[:, t]], dim=-1)
        var_sum += total_variance(*model.predict_all(x))
        state = task.obs_postproc(state, model.predict_expectation(x)[0])
    torch.testing.assert_close(bonus[:, 0], plain[:, 0] + 0.5 * var_sum)


def test_planner_refuses_half_configured_settings() -> None:
    with pytest.raises(ValueError, match="needs a bonus beta"):
        PlannerConfig(bonus_kind="variance")
    with pytest.raises(ValueError, match="not one of epistemic, variance"):
        PlannerConfig(bonus_kind="tv", epistemic_bonus=1.0)
    task = make_task("cartpole")
    with pytest.raises(ValueError, match="needs the value V"):
        MPCPlanner(task, _small_ensemble(task), PlannerConfig(terminal_value=ValueConfig()),
                   torch.Generator())
    with pytest.raises(ValueError, match="must be in"):
        ValueConfig(discount=1.5)


@pytest.mark.parametrize("argv, message", [
    (["--bonus-kind", "variance"],
     "--bonus-kind variance needs --epistemic-bonus BETA != 0"),
    (["--bonus-kind", "epistemic"],
     "--bonus-kind epistemic needs --epistemic-bonus BETA != 0"),
    (["--value-discount", "0.9"], "--value-discount 0.9 needs --terminal-value"),
    (["--value-lambda", "0.5"], "--value-lambda 0.5 needs --terminal-value"),
    (["--terminal-value", "--value-discount", "1.5"], "--value-discount 1.5 is not in (0, 1]"),
    (["--terminal-value", "--value-lambda", "2"], "--value-lambda 2 is not in [0, 1]"),
])
def test_command_line_refuses_in_one_line(argv: list[str], message: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        resolve(LAUNCHERS["mountain_car"], argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"python -m runs.mountain_car: error: {message}")
    assert err.count("\n") == 1


def test_command_line_sets_value_and_kind() -> None:
    settings = resolve(LAUNCHERS["mountain_car"], [
        "--terminal-value", "--value-lambda", "1", "--epistemic-bonus", "2",
        "--bonus-kind", "variance"])
    planner = settings.preset.planner
    assert planner.terminal_value == ValueConfig(discount=0.99, lam=1.0)
    assert (planner.bonus_kind, planner.epistemic_bonus) == ("variance", 2.0)
    # the default kind is stored as None: the same settings as a run that does not name it
    explicit = resolve(LAUNCHERS["mountain_car"], ["--epistemic-bonus", "2", "--bonus-kind",
                                                   "epistemic"])
    assert explicit.config() == resolve(LAUNCHERS["mountain_car"],
                                        ["--epistemic-bonus", "2"]).config()


def test_a_value_run_is_named_value_and_tagged_by_its_own_settings_only() -> None:
    """The directory says ``-value``; a record tags only the value settings that differ from
    ``--terminal-value``'s defaults, not the whole value config against a planner without one."""
    from runs.record import record_name

    plain = resolve(LAUNCHERS["mountain_car"], ["--terminal-value", "--epistemic-bonus", "1",
                                                "--eval-every", "3"])
    assert plain.run_name == "mountain_car-ensemble-tsinf-bonus1-fast-value-eval3-s0"
    assert record_name(plain.config()) == "mountain_car-ensemble-tsinf-bonus1-fast-value-eval3-s0"
    shorter = resolve(LAUNCHERS["mountain_car"], ["--terminal-value", "--value-lambda", "0.5",
                                                  "--seed", "2"])
    assert record_name(shorter.config()) == "mountain_car-ensemble-tsinf-fast-value-lam0.5-s2"


def test_config_of_a_run_from_before_the_options_reads_the_same() -> None:
    """Off, both settings are null, so a config.json written before they existed (no such keys)
    is the same settings and such a run resumes."""
    today = resolve(LAUNCHERS["cartpole"], []).config()
    assert (today["planner"]["bonus_kind"], today["planner"]["terminal_value"]) == (None, None)
    before = {**today, "planner": {k: v for k, v in today["planner"].items()
                                   if k not in ("bonus_kind", "terminal_value")}}
    assert first_difference(before, today) is None


def _tiny_run(trials: int, resume: dict[str, Any] | None = None) -> tuple[list[Any], dict[str, Any]]:
    task = replace(make_task("mountain_car_tv"), episode_length=15)
    streams = Streams.from_seed(3)
    model = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim,
                                  EnsembleConfig(hidden=(16,), weight_decays=(0.0, 0.0),
                                                 epochs=2, num_members=2),
                                  streams.init)
    planner = PlannerConfig(horizon=4, num_particles=2, cem=CEMConfig(population=8, elite_fraction=0.25),
                            epistemic_bonus=1.0, bonus_kind="variance",
                            terminal_value=ValueConfig(rounds=1, steps_per_round=5, hidden=(8,)))
    saved: dict[str, Any] = {}
    results = run_pets(task, model, planner, trials, streams, hooks=Hooks(
        save_checkpoint=lambda state: saved.update(state)), eval_every=1, resume=resume)
    return results, saved


def test_run_with_value_resumes_as_it_would_have_gone_on() -> None:
    whole, _ = _tiny_run(2)
    first, checkpoint = _tiny_run(1)
    assert checkpoint["value"]["fitted"]
    rest, _ = _tiny_run(2, resume=checkpoint)
    assert [r.ret for r in whole] == [r.ret for r in first + rest]
    assert [r.eval_return for r in whole] == [r.eval_return for r in first + rest]
    assert all(r.value_mse is not None and r.region_share is not None for r in whole[1:])


def test_the_tools_plan_with_the_checkpoints_value(tmp_path) -> None:
    """runs.evaluate plans a value run with the value its checkpoint holds (before, the planner
    refused to plan without one); a replayed trial's model has no value to go with it: one line."""
    from runs import evaluate
    from runs.inspect.run_model import load_run_model, load_run_value
    from runs.launch import runner
    from runs.rundir import load_checkpoint

    run_dir = runner.main(LAUNCHERS["mountain_car"], [
        "--terminal-value", "--epistemic-bonus", "1", "--trials", "1", "--episode-length", "15",
        "--population", "20", "--particles", "5", "--horizon", "5", "--epochs", "1",
        "--threads", "1", "--no-progress", "--no-tensorboard", "--out", str(tmp_path)])
    settings, _ = load_run_model(run_dir)
    value = load_run_value(run_dir, settings)
    assert value is not None and value.fitted
    saved = TerminalValue(settings.task, settings.preset.planner.terminal_value, torch.Generator())
    saved.set_state(load_checkpoint(run_dir / "checkpoint.pt")["value"])
    obs = torch.tensor([[-0.5, 0.0], [0.3, 0.05]])
    assert torch.equal(value(obs), saved(obs)) and bool(value(obs).abs().sum() > 0)
    [own] = evaluate.evaluate(run_dir, [], 1, seed=0)
    assert len(own.returns) == 1 and own.planner.terminal_value is not None
    with pytest.raises(ValueError, match=r"--trial 1: .* plans with a terminal value, which its "
                                         r"checkpoint keeps only as fitted after its last trial"):
        evaluate.evaluate(run_dir, [], 1, seed=0, trial=1)


def _random_episode(task: Any, seed: int) -> tuple[Tensor, Tensor, Tensor]:
    """One episode of uniform random actions (``run_pets``'s trial 0): ``obs, act, next_obs``."""
    saved: dict[str, Any] = {}
    model = _small_ensemble(task)
    run_pets(task, model, PlannerConfig(num_particles=5), 0, Streams.from_seed(seed),
             hooks=Hooks(save_checkpoint=lambda state: saved.update(state)))
    buffer = saved["buffer"]
    return buffer["obs"], buffer["act"], buffer["next_obs"]


def test_no_predicted_return_leaves_the_value_s_bounds() -> None:
    """After a fit on one random episode of mountain car, every predicted return, from states far
    outside the data and over random action sequences, lies within ``H r_max + max(0, gamma^H
    max target)`` and ``H r_min + min(0, gamma^H min target)`` (r: the per-step reward, 100 at
    the goal, -0.1 a^2 for |a| <= 1; a particle that reaches the goal gets no value after it).
    An unbounded MLP extrapolates beyond both (docs/design.md section 11.4)."""
    task = replace(make_task("mountain_car"), episode_length=200)
    obs, act, next_obs = _random_episode(task, seed=1)
    model = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim,
                                  EnsembleConfig(hidden=(32, 32), weight_decays=(0.0,) * 3,
                                                 epochs=5),
                                  torch.Generator().manual_seed(0))
    from pets_torch.buffer import model_data

    model.fit(*model_data(task, obs, act, next_obs), torch.Generator().manual_seed(1))
    config = ValueConfig(rounds=2, steps_per_round=200)
    value = TerminalValue(task, config, torch.Generator().manual_seed(2))
    seen: list[Tensor] = []
    targets = value.targets

    def recorded(*transitions: Tensor) -> Tensor:  # the targets each round trains on
        seen.append(targets(*transitions))
        return seen[-1]

    value.targets = recorded  # type: ignore[method-assign, assignment]
    value.fit(obs, act, next_obs, torch.Generator().manual_seed(3))
    low, high = float(seen[-1].min()), float(seen[-1].max())
    g = torch.Generator().manual_seed(4)
    far = torch.cat([torch.rand(30, 2, generator=g) * 2e3 - 1e3,  # far outside the data
                     torch.tensor([[1e6, 0.0], [-1e6, 0.0], [0.0, 1e6], [0.0, -1e6],
                                   [1e6, 1e6], [-1e6, -1e6], [1e6, -1e6], [-1e6, 1e6]])])
    with torch.no_grad():
        values = value(far)
    assert float(values.max()) <= high + 1e-4 and float(values.min()) >= low - 1e-4
    h = 30
    tail = config.discount ** h
    upper, lower = h * 100.0 + max(0.0, tail * high), h * -0.1 + min(0.0, tail * low)
    for start in [*far[::4], obs[0], obs[-1]]:
        actions = torch.rand(64, h, 1, generator=g) * 2 - 1
        with torch.no_grad():
            returns = rollout_returns(task, model, start, actions, 5, "tsinf", g,
                                      terminal_value=value, value_discount=config.discount)
        finite = returns[torch.isfinite(returns)]
        assert float(finite.max()) <= upper + 1e-3, (start.tolist(), float(finite.max()), upper)
        assert float(finite.min()) >= lower - 1e-3, (start.tolist(), float(finite.min()), lower)


def _first_mpc_actions(bonus: float) -> Tensor:
    """The actions of trial 1 of a tiny mountain car run with the terminal value and bonus."""
    task = replace(make_task("mountain_car"), episode_length=50)
    streams = Streams.from_seed(0)
    model = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim,
                                  EnsembleConfig(hidden=(32, 32), weight_decays=(0.0,) * 3,
                                                 epochs=5),
                                  streams.init)
    planner = PlannerConfig(horizon=10, num_particles=5,
                            cem=CEMConfig(population=20, elite_fraction=0.2, iterations=3),
                            epistemic_bonus=bonus, terminal_value=ValueConfig())
    saved: dict[str, Any] = {}
    run_pets(task, model, planner, 1, streams,
             hooks=Hooks(save_checkpoint=lambda state: saved.update(state)))
    return saved["buffer"]["act"][task.episode_length:]


def test_the_bonus_still_steers_a_plan_with_the_value() -> None:
    """With the value unbounded, the planner's returns on mountain car reached 3e7 after one
    random episode of 50 steps, and a float32 return could not hold a bonus of order 1: bonus
    0 and 1 planned the same first MPC trial. Bounded, the bonus changes its actions."""
    plain, bonus = _first_mpc_actions(0.0), _first_mpc_actions(1.0)
    assert plain.shape == bonus.shape == (50, 1)
    assert not torch.equal(plain, bonus)


def test_the_bounds_are_in_the_checkpoint_and_an_old_one_loads_unbounded() -> None:
    task = make_task("mountain_car")
    config = ValueConfig(rounds=1, steps_per_round=20, hidden=(8,))
    value = TerminalValue(task, config, torch.Generator().manual_seed(0))
    chain = _mountain_car_chain()
    value.fit(*chain, torch.Generator().manual_seed(1))
    state = value.get_state()
    assert state["obs_low"].tolist() == [-0.5, 0.0] and state["obs_high"].tolist() == [-0.25, 0.0625]
    # one round: its targets are those of the unfitted V (zero)
    first = TerminalValue(task, config, torch.Generator()).targets(*chain)
    assert (float(state["low"]), float(state["high"])) == (float(first.min()), float(first.max()))
    copy = TerminalValue(task, config, torch.Generator().manual_seed(5))
    copy.set_state(state)
    far = torch.tensor([[100.0, 100.0], [-100.0, -100.0]])
    with torch.no_grad():
        assert torch.equal(copy(far), value(far))
        assert float(value(far).max()) <= float(state["high"])
        assert float(value(far).min()) >= float(state["low"])
    old = TerminalValue(task, config, torch.Generator().manual_seed(5))
    old.set_state({k: v for k, v in state.items()
                   if k not in ("obs_low", "obs_high", "low", "high")})
    assert old.obs_low.isinf().all() and old.obs_high.isinf().all()
    assert float(old.low) == -float("inf") and float(old.high) == float("inf")
    # unbounded, as that run planned: the MLP itself, with no clamp or clip
    with torch.no_grad():
        raw = old.net(old.inputs(far))[:, 0] * old.scale + old.offset
        assert torch.equal(old(far), raw)
