"""``runs.evaluate``: a finished run's model replanned with other planner sizes, from the same
resets; one-line errors for bad variants."""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from runs import evaluate
from runs.inspect import run_model
from runs.inspect.run_model import state_arrays
from runs.launch import runner
from runs.launch.launchers import LAUNCHERS
from runs.launch.settings import without_flag
from usage import usage_error

TINY = ["--trials", "1", "--episode-length", "10", "--population", "20", "--particles", "5",
        "--horizon", "5", "--threads", "1", "--no-progress", "--no-tensorboard",
        "--optimizer", "cem"]  # the variants below change CEM into iCEM


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    launcher = LAUNCHERS["cartpole"]
    out = tmp_path_factory.mktemp("runs")
    return runner.main(launcher, [*TINY, "--out", str(out)])


def test_variants_replan_the_same_episodes(run_dir):
    results = evaluate.evaluate(run_dir, ["population=40,particles=10", "horizon=3"], 2, seed=7)
    assert [r.label for r in results] == ["run", "population=40,particles=10", "horizon=3"]
    own, bigger, shorter = (r.planner for r in results)
    assert (own.cem.population, own.num_particles, own.horizon) == (20, 5, 5)
    assert (bigger.cem.population, bigger.cem.elites, bigger.num_particles) == (40, 4, 10)
    assert shorter.horizon == 3 and shorter.cem == own.cem
    assert all(len(r.returns) == 2 and r.ms_per_step > 0 for r in results)
    # episode i depends on its seed alone: the same as episode 0 of a run started at seed + i
    again = evaluate.evaluate(run_dir, ["population=40,particles=10"], 1, seed=8)
    assert again[0].returns[0] == results[0].returns[1]
    assert again[1].returns[0] == results[1].returns[1]
    assert results[0].returns != results[1].returns  # another planner, other actions


def test_optimizer_variant_takes_the_presets_icem_then_the_other_keys(run_dir):
    settings, _ = run_model.load_run_model(run_dir)
    base, preset = settings.preset.planner, settings.preset
    icem = evaluate.planner_variant(base, "optimizer=icem", preset)
    assert icem.cem == preset.optimizer("icem") and icem.cem.optimizer == "icem"
    tuned = evaluate.planner_variant(base, "population=30,noise_beta=0.5,optimizer=icem", preset)
    assert (tuned.cem.population, tuned.cem.elites, tuned.cem.noise_beta) == (30, 3, 0.5)
    assert tuned.cem.population_decay == preset.optimizer("icem").population_decay
    half = evaluate.planner_variant(base, "init_std_scale=0.5", preset)
    assert half.cem == replace(base.cem, init_std_scale=0.5)
    [own, other] = evaluate.evaluate(run_dir, ["optimizer=icem,population=20"], 1, seed=3)
    assert other.planner.cem.optimizer == "icem" and own.returns != other.returns


def test_members_variant_plans_with_the_first_members(run_dir):
    settings, model = run_model.load_run_model(run_dir)
    one = evaluate.model_variant(model, "members=1,population=40")
    assert one.num_members == 1 and evaluate.model_variant(model, "horizon=3") is model
    [own, single] = evaluate.evaluate(run_dir, ["members=1"], 1, seed=5)
    assert (own.members, single.members) == (5, 1) and single.planner == own.planner
    assert single.returns != own.returns  # one model's plans, not five's
    [again] = evaluate.evaluate(run_dir, ["members=5"], 1, seed=5)[1:]
    assert again.returns == own.returns  # all five members: the run's own planner


@pytest.fixture(scope="module")
def other_seed(tmp_path_factory) -> Path:
    """A second cartpole run (seed 1, 2 trials): other transitions, the same task."""
    launcher = LAUNCHERS["cartpole"]
    out = tmp_path_factory.mktemp("other")
    return runner.main(launcher,
                    [*without_flag(TINY, "--trials"), "--trials", "2", "--seed", "1", "--out", str(out)])


def same_state(a, b) -> bool:
    """Whether two models' parameters, normalisers and optimiser states are equal bit for bit."""
    x, y = state_arrays(a.get_state()), state_arrays(b.get_state())
    return len(x) == len(y) and all(np.array_equal(u, v) for u, v in zip(x, y))


@pytest.mark.parametrize("model", ["ensemble", "epinet"])
def test_replayed_fits_give_the_checkpoints_model_bit_for_bit(tmp_path, model):
    launcher = LAUNCHERS["cartpole"]
    run = runner.main(launcher,
                   [*without_flag(TINY, "--trials"), "--trials", "3", "--model", model, "--out", str(tmp_path)])
    _, saved = run_model.load_run_model(run)
    _, replayed = run_model.load_run_model(run, 3)
    _, earlier = run_model.load_run_model(run, 2)
    _, more = run_model.load_run_model(run, data_dir=run)  # trials 1-3's fits and one on all
    assert same_state(saved, replayed)
    assert not same_state(saved, earlier) and not same_state(saved, more)


def test_refits_plan_with_the_run_init_on_the_chosen_data(run_dir, other_seed):
    [checkpoint] = evaluate.evaluate(run_dir, [], 1, seed=4)
    [own] = evaluate.evaluate(run_dir, [], 1, seed=4, trial=1)
    [same] = evaluate.evaluate(run_dir, [], 1, seed=4, trial=1, data_dir=run_dir)
    [other] = evaluate.evaluate(run_dir, [], 1, seed=4, trial=1, data_dir=other_seed)
    [later] = evaluate.evaluate(run_dir, [], 1, seed=4, trial=2, data_dir=other_seed)
    assert own.returns == same.returns == checkpoint.returns  # a 1-trial run: trial 1's model
    assert other.returns != own.returns  # the other run's random rollout, another model
    assert later.returns != other.returns  # and its trial 1 as well: a second fit
    _, model = run_model.load_run_model(run_dir, 2, data_dir=other_seed)
    _, again = run_model.load_run_model(run_dir, 2, data_dir=other_seed)
    assert same_state(model, again)  # the replay is deterministic


def test_propagation_variant_plans_the_mean_model(run_dir):
    [own, mean, one] = evaluate.evaluate(run_dir, ["propagation=expectation",
                                                   "propagation=ts1,members=1"], 1, seed=6)
    assert (own.planner.propagation, mean.planner.propagation) == ("tsinf", "expectation")
    assert mean.planner.cem == own.planner.cem and mean.returns != own.returns
    assert (one.members, one.planner.propagation) == (1, "ts1")
    [also] = evaluate.evaluate(run_dir, ["propagation=expectation,members=2"], 1, seed=6)[1:]
    assert also.members == 2  # one particle per candidate: any number of members plans


def test_pessimistic_variants_score_or_penalise_the_spread(run_dir):
    """``kappa`` and ``bonus`` set the planner's index-spread weight and per-step epistemic
    weight, the rest of it the run's; each plans other actions from the same resets."""
    [own, kappa, bonus] = evaluate.evaluate(run_dir, ["kappa=-2", "bonus=-1,kappa=0"], 1, seed=4)
    assert (own.planner.index_spread_weight, own.planner.epistemic_bonus) == (0.0, 0.0)
    assert kappa.planner == replace(own.planner, index_spread_weight=-2.0)
    assert bonus.planner == replace(own.planner, epistemic_bonus=-1.0)
    assert len({own.returns, kappa.returns, bonus.returns}) == 3


def test_table_and_json(run_dir, tmp_path, capsys):
    out = tmp_path / "eval.json"
    results = evaluate.main([str(run_dir), "--planner", "iterations=2", "--episodes", "1",
                             "--out", str(out)])
    table = capsys.readouterr().out
    assert table.splitlines()[0] == f"model: {run_dir}'s checkpoint"
    assert "| iterations=2 | cem | tsinf | 20 | 5 | 5 | 2 | 5 | 0 | 0 | " in table
    assert f"{results[1].returns[0]:.1f} |" in table
    assert out.read_text().count('"planner"') == 2 and '"members": 5' in out.read_text()
    assert '"kappa": 0.0' in out.read_text()


@pytest.mark.parametrize("flags, message", [
    (["--planner", "particles=7"], "num_particles=7 must be a multiple of num_members=5"),
    (["--planner", "elites=3"], "'elites=3' is not key=value with key one of optimizer, population"),
    (["--planner", "horizon=x"], "horizon=x is not an integer"),
    (["--planner", "horizon=0"], "horizon=0 must be >= 1"),
    (["--planner", "optimizer=mppi"], "optimizer=mppi is not one of cem, icem"),
    (["--planner", "noise_beta=-1"], "noise_beta=-1 is not a number >= 0"),
    # the run plans with CEM: a noise exponent would make it iCEM unasked, as the launchers refuse
    (["--planner", "noise_beta=1"],
     "--planner 'noise_beta=1': noise_beta=1 needs optimizer=icem (got optimizer=cem, which "
     "samples white noise)"),
    (["--planner", "optimizer=cem,noise_beta=2"], "noise_beta=2 needs optimizer=icem"),
    (["--planner", "init_std_scale=0"], "init_std_scale=0 is not a number > 0"),
    (["--planner", "members=0"], "members=0 must be in 1..5"),
    (["--planner", "propagation=ts2"], "propagation=ts2 is not one of ts1, tsinf, expectation"),
    (["--planner", "members=6"], "members=6 must be in 1..5"),
    (["--planner", "members=two"], "members=two is not an integer"),
    (["--planner", "members=2"], "particles=5 must be a multiple of members=2"),
    (["--planner", "kappa=x"], "kappa=x is not a finite number"),
    (["--planner", "bonus=inf"], "bonus=inf is not a finite number"),
    (["--planner", "propagation=ts1,kappa=-1"], "needs propagation tsinf"),
    (["--episodes", "0"], "--episodes"),
])
def test_bad_variants_are_one_line_and_exit_2(run_dir, capsys, flags, message):
    assert message in usage_error(evaluate.main, [str(run_dir), *flags], capsys)


@pytest.mark.parametrize("where", ["a_file/x.json", "."])
def test_an_unwritable_out_stops_before_the_episodes(run_dir, tmp_path, capsys, monkeypatch, where):
    monkeypatch.setattr(evaluate, "evaluate", lambda *a: pytest.fail("episodes ran"))
    (tmp_path / "a_file").write_text("")  # nothing can be made below a file
    err = usage_error(evaluate.main, [str(run_dir), "--out", str(tmp_path / where)], capsys)
    assert f"--out {tmp_path / where}: cannot write there" in err


def test_bad_refits_are_one_line_and_exit_2(run_dir, tmp_path, capsys):
    launcher = LAUNCHERS["mountain_car"]
    car = runner.main(launcher, [*TINY, "--out", str(tmp_path)])
    err = usage_error(evaluate.main, [str(run_dir), "--data", str(car)], capsys)
    assert f"--data {car}: a run of mountain_car" in err and "not of cartpole" in err
    err = usage_error(evaluate.main, [str(run_dir), "--data", str(tmp_path)], capsys)
    assert f"--data {tmp_path}: no checkpoint.pt and config.json" in err
    err = usage_error(evaluate.main, [str(run_dir), "--trial", "3"], capsys)
    assert "--trial 3:" in err and ("has trials 0-1, and trial T's model is fitted on the "
                                    "trials before T, so T is one of 1..2") in err
    assert "--trial" in usage_error(evaluate.main, [str(run_dir), "--trial", "0"], capsys)


def test_not_a_run_directory(tmp_path, capsys):
    assert "no checkpoint.pt" in usage_error(evaluate.main, [str(tmp_path)], capsys)


def test_replanning_dtype_is_the_runs_unless_the_cpu_lacks_bfloat16(tmp_path, monkeypatch, capsys):
    """``--dtype auto`` replans a bfloat16 run in bfloat16 where the CPU multiplies it, else in
    float32 with a note; the fits replayed do not depend on the dtype (training is float32)."""
    from pets_torch import precision

    launcher = LAUNCHERS["cartpole"]
    run = runner.main(launcher,
                   [*without_flag(TINY, "--trials"), "--trials", "2", "--dtype", "bfloat16",
                    "--out", str(tmp_path)])
    capsys.readouterr()
    monkeypatch.setattr(precision, "native_bfloat16", lambda device: True)
    settings, model16 = run_model.load_run_model(run, 2)
    assert settings.model_config.planning_dtype == "bfloat16" and capsys.readouterr().err == ""
    monkeypatch.setattr(precision, "native_bfloat16", lambda device: False)
    settings, model32 = run_model.load_run_model(run, 2)
    assert settings.model_config.planning_dtype == "float32"
    assert capsys.readouterr().err.splitlines() == [
        "note: planning in float32, not the run's bfloat16: cpu has no bfloat16 matmuls in "
        "hardware; pass --dtype bfloat16 to plan in bfloat16 anyway (emulated, many times slower)"]
    assert same_state(model16, model32)
    settings, _ = run_model.load_run_model(run, dtype="bfloat16")  # insisting is allowed
    assert settings.model_config.planning_dtype == "bfloat16"
    [own] = evaluate.evaluate(run, [], 1, seed=2, dtype="float32")
    assert own.dtype == "float32" and "| float32 |" in evaluate.format_table([own])


def test_the_caption_says_which_model_planned(tmp_path):
    run, other = tmp_path / "run", tmp_path / "other"
    assert evaluate.model_caption(run, 100, other) == (
        f"model: {run}'s, refit on {other}'s transitions up to trial 100")
    assert evaluate.model_caption(run, None, other) == (
        f"model: {run}'s, refit on {other}'s transitions through all its trials")
    assert evaluate.model_caption(run, 3) == f"model: {run}'s, its fits replayed up to trial 3"
