"""Model-quality scores on synthetic data whose answers are known."""
import json
import math
from pathlib import Path

import pytest
import torch

from pets_torch.model_scores import (
    calibration,
    consecutive_sets,
    dyadic_sets,
    joint_nll,
    random_sets,
    score,
)
from pets_torch.uncertainty import predictive_nll
from runs import quality
from usage import tiny_cartpole_run, usage_error

SIGMA = 0.1
SHIFT = 0.5


class KnownModel:
    """``predict_all`` from fixed per-index offsets added to the true mean ``sin(x)``:
    ``offsets [K, N, d]`` (zeros: the true model)."""

    def __init__(self, offsets: torch.Tensor, sigma: float = SIGMA):
        self.offsets, self.sigma = offsets, sigma

    def predict_all(self, inputs, num_indices, generator):
        mean = torch.sin(inputs)[None] + self.offsets
        return mean, torch.full_like(mean, 2 * math.log(self.sigma))


def episodes(num: int, length: int, shift: float, gen: torch.Generator):
    """``num`` episodes of ``length`` rows, ``y = sin(x) + c_e + noise``, ``c_e ~ N(0, shift^2)``
    shared by each episode's rows (an error that a trajectory's steps share)."""
    x = torch.rand(num * length, 2, generator=gen) * 4 - 2
    c = (torch.randn(num, 1, 2, generator=gen) * shift).expand(num, length, 2).reshape(-1, 2)
    y = torch.sin(x) + c + SIGMA * torch.randn(num * length, 2, generator=gen)
    return x, y, c


def test_the_true_model_scores_the_true_log_likelihood():
    gen = torch.Generator().manual_seed(0)
    x, y, _ = episodes(40, 50, 0.0, gen)
    s = score(KnownModel(torch.zeros(4, x.shape[0], 2)), x, y, gen, episode_lengths=[50] * 40)
    entropy = 2 * 0.5 * math.log(2 * math.pi * math.e * SIGMA**2)  # two dims
    for value in (s.marginal_nll, s.joint_random, s.joint_dyadic, s.joint_consecutive):
        assert value == pytest.approx(entropy, abs=0.05)
    assert s.mse == pytest.approx(SIGMA**2, rel=0.1)
    assert s.epistemic_var == 0.0
    assert s.aleatoric_var == pytest.approx(SIGMA**2, rel=1e-6)


def test_spread_that_ignores_shared_errors_scores_worse_jointly_than_marginally():
    gen = torch.Generator().manual_seed(1)
    k, num, length = 64, 60, 20
    x, y, _ = episodes(num, length, SHIFT, gen)
    n = x.shape[0]
    # Same marginal spread, two structures: one offset per index for all rows (a shared error,
    # as the data have) against a fresh offset for every row.
    shared = KnownModel((torch.randn(k, 1, 2, generator=gen) * SHIFT).expand(k, n, 2))
    independent = KnownModel(torch.randn(k, n, 2, generator=gen) * SHIFT)
    lengths = [length] * num
    s_shared = score(shared, x, y, gen, num_indices=k, episode_lengths=lengths)
    s_indep = score(independent, x, y, gen, num_indices=k, episode_lengths=lengths)
    assert s_indep.marginal_nll == pytest.approx(s_shared.marginal_nll, abs=0.3)
    assert s_indep.joint_consecutive > s_indep.marginal_nll + 0.3
    assert s_shared.joint_consecutive < s_shared.marginal_nll - 0.1
    assert s_shared.joint_consecutive < s_indep.joint_consecutive - 0.5
    # An overconfident model (no spread at all, the true noise) is punished jointly as much
    # as marginally: its indices act as one.
    one = score(KnownModel(torch.zeros(k, n, 2)), x, y, gen, num_indices=k, episode_lengths=lengths)
    assert one.joint_consecutive == pytest.approx(one.marginal_nll, abs=1e-9)
    assert one.marginal_nll > s_shared.marginal_nll + 1.0


def test_centred_nll_says_whether_the_spread_of_the_means_earns_the_score():
    gen = torch.Generator().manual_seed(5)
    k = 64
    x, y, _ = episodes(60, 20, SHIFT, gen)  # errors the indices' offsets can explain
    n = x.shape[0]
    offsets = torch.randn(k, 1, 2, generator=gen) * SHIFT
    offsets = (offsets - offsets.mean(0)).expand(k, n, 2)  # index-mean: the true mean
    spread = score(KnownModel(offsets), x, y, gen, num_indices=k)
    assert spread.marginal_nll < spread.centred_nll - 1.0
    # the same spread where the data have no such error only costs
    x0, y0, _ = episodes(60, 20, 0.0, gen)
    idle = score(KnownModel(offsets), x0, y0, gen, num_indices=k)
    assert idle.marginal_nll > idle.centred_nll + 0.3
    true = score(KnownModel(torch.zeros(k, n, 2)), x0, y0, gen, num_indices=k)
    assert true.centred_nll == pytest.approx(true.marginal_nll, abs=1e-9)
    assert idle.centred_nll == pytest.approx(true.centred_nll, abs=1e-6)


def test_joint_nll_of_one_index_is_the_mean_marginal_nll():
    gen = torch.Generator().manual_seed(2)
    mean, logvar = torch.randn(1, 30, 3, generator=gen), torch.randn(1, 30, 3, generator=gen)
    y = torch.randn(30, 3, generator=gen)
    sets = torch.arange(30).view(3, 10)
    marginal = predictive_nll(mean, logvar, y)
    assert torch.allclose(joint_nll(mean, logvar, y, sets), marginal.view(3, 10).mean(1))


def test_sets_of_each_kind():
    gen = torch.Generator().manual_seed(3)
    r = random_sets(50, 10, 7, gen)
    assert r.shape == (7, 10) and all(len(set(row.tolist())) == 10 for row in r)
    c = consecutive_sets([25, 12, 30], 10)
    assert c.tolist()[:2] == [list(range(0, 10)), list(range(10, 20))]
    assert c.tolist()[2] == list(range(25, 35))  # never across the end of an episode
    assert c.shape == (2 + 1 + 3, 10)
    with pytest.raises(ValueError, match="tau=40"):
        consecutive_sets([25, 30], 40)
    # Two tight clusters far apart: a dyadic set's rows come from its anchors' neighbourhoods.
    x = torch.cat([torch.randn(40, 2, generator=gen) * 0.01 + 5 * i for i in range(4)])
    d = dyadic_sets(x, 10, 20, gen)
    assert d.shape == (20, 10)
    clusters = d // 40
    for row in clusters:
        assert len(set(row[0::2].tolist())) == 1 and len(set(row[1::2].tolist())) == 1


def test_calibration_ranks_inputs_as_their_errors():
    gen = torch.Generator().manual_seed(4)
    var = torch.rand(2000, generator=gen) + 0.01
    err = var * torch.randn(2000, generator=gen) ** 2  # squared error with expectation var
    cal = calibration(var, err, bins=5)
    assert len(cal.predicted) == 5 and list(cal.predicted) == sorted(cal.predicted)
    assert cal.rank_correlation > 0.3
    for p, o in zip(cal.predicted, cal.observed):
        assert o == pytest.approx(p, rel=0.35)
    assert calibration(var, torch.rand(2000, generator=gen), 5).rank_correlation < 0.1


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A tiny cartpole ensemble run of 2 trials."""
    return tiny_cartpole_run(tmp_path_factory.mktemp("runs"), 2, 30, "--epochs", "2")


def test_the_command_line_scores_a_runs_models_on_its_later_trials(run_dir, tmp_path, capsys):
    out = tmp_path / "scores"
    results = quality.main([str(run_dir), "--trials", "1,2", "--heldout", "2", "--tau", "5",
                            "--threads", "1", "--out", str(out)])
    text = capsys.readouterr().out
    # trial 1's model on trials 1-2 (60 transitions), trial 2's on trial 2 alone
    assert [(r.trial, r.transitions, r.heldout) for r in results] == [
        (1, 60, f"{run_dir.name} trials 1-2"), (2, 30, f"{run_dir.name} trials 2-2")]
    for r in results:
        s = r.scores
        assert s.num_indices == 5 and s.tau == 5 and s.mse > 0 and s.epistemic_var > 0
        assert all(math.isfinite(v) for v in (s.marginal_nll, s.joint_random, s.joint_dyadic,
                                             s.joint_consecutive))
    assert text.count(f"| {run_dir.name} | ensemble |") == 2
    saved = json.loads((out / "quality.json").read_text())
    assert [row["trial"] for row in saved] == [1, 2]
    assert saved[0]["scores"]["mse"] == pytest.approx(results[0].scores.mse)
    assert (out / "quality.md").read_text().strip() == text.strip()
    assert (out / "calibration.png").stat().st_size > 0


def test_final_scores_the_checkpoints_model_on_another_runs_trials(run_dir, tmp_path, capsys):
    other = tiny_cartpole_run(tmp_path / "other", 3, 30, "--epochs", "2", "--seed", "1")
    results = quality.main([str(run_dir), "--trials", "1", "--final", "--data", str(other),
                            "--from", "2", "--heldout", "2", "--tau", "5", "--threads", "1"])
    # trial 1's model (fits replayed on the other run's data) and the checkpoint's, which
    # plans trial 3 of a run of trials 0-2, both on the other run's trials 2-3
    assert [(r.trial, r.transitions, r.heldout) for r in results] == [
        (1, 60, f"{other.name} trials 2-3"), (3, 60, f"{other.name} trials 2-3")]
    assert results[0].scores.mse != results[1].scores.mse
    assert "| NLL, means centred |" in capsys.readouterr().out


def test_set_replays_the_fits_with_a_model_setting_changed(run_dir, capsys):
    args = [str(run_dir), "--trials", "2", "--heldout", "1", "--tau", "5", "--threads", "1"]
    [own] = quality.main(args)
    [floored] = quality.main([*args, "--set", "min_logvar_gap=9"])
    assert floored.model == "ensemble with min_logvar_gap=9"
    assert own.model == "ensemble" and floored.scores.marginal_nll != own.scores.marginal_nll


@pytest.mark.parametrize("args, needle", [
    (["--trials", "3"], "nothing held out from trial 3 on"),
    (["--trials", "1", "--set", "bogus=1"], "'bogus=1' is not key=value with key a numeric "
     "setting of EnsembleConfig: "),
    (["--trials", "1", "--set", "epochs=x"], "epochs=x is not a number of type int"),
    (["--trials", "1", "--set", "min_logvar_gap=20"], "min_logvar_gap=20.0 must be in [0, "),
    (["--final", "--set", "epochs=1"], "--final scores the checkpoint's model, which has none"),
    ([], "nothing to score"),
    (["--final"], "give --data OTHER_RUN and --from A"),
    (["--trials", "1", "--from", "5"], "nothing held out from trial 5 on"),
    (["--trials", "x"], "not a comma-separated list"),
    (["--trials", "0"], "every entry must be >= 1"),
])
def test_bad_input_is_one_line_and_exit_2(run_dir, args, needle, capsys):
    assert needle in usage_error(quality.main, [str(run_dir), *args], capsys)


def test_a_directory_that_is_not_a_run_is_one_line_and_exit_2(tmp_path, capsys):
    assert "not a run directory" in usage_error(quality.main, [str(tmp_path), "--trials", "1"],
                                                capsys)
