"""The epistemic reward: it adds beta * JSD per step and particle, and evaluation runs without it."""
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from pets_torch.ensemble import EnsembleConfig, ProbabilisticEnsemble
from pets_torch.mpc import rollout_returns
from pets_torch.tasks import make_task
from pets_torch.uncertainty import epistemic_jsd
from runs.rundir import read_trials


def test_bonus_adds_beta_times_summed_jsd():
    task = make_task("cartpole")
    model = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim,
                                  EnsembleConfig(hidden=(16,), weight_decays=(0.0, 0.0)),
                                  torch.Generator().manual_seed(0))
    actions = torch.rand(4, 3, 1, generator=torch.Generator().manual_seed(1)) * 6 - 3
    obs = torch.zeros(4)
    plain = rollout_returns(task, model, obs, actions, 5, "expectation", torch.Generator())
    bonus = rollout_returns(task, model, obs, actions, 5, "expectation", torch.Generator(),
                            epistemic_bonus=0.5)
    # Replay the deterministic expectation rollout and sum the JSD along it.
    state, jsd_sum = obs.expand(4, -1), torch.zeros(4)
    for t in range(3):
        x = torch.cat([task.obs_preproc(state), actions[:, t]], dim=-1)
        m, lv = model.predict_all(x)
        jsd_sum += epistemic_jsd(m, lv)
        state = task.obs_postproc(state, model.predict_expectation(x)[0])
    torch.testing.assert_close(bonus[:, 0], plain[:, 0] + 0.5 * jsd_sum)
    assert bool((jsd_sum > 0).all())


@pytest.mark.slow
def test_eval_episodes_and_uncertainty_columns(tmp_path):
    args = ["--trials", "2", "--episode-length", "12", "--population", "20", "--particles", "5",
            "--horizon", "4", "--no-progress", "--threads", "1", "--epistemic-bonus", "0.5",
            "--eval-every", "1", "--out", str(tmp_path)]
    proc = subprocess.run([sys.executable, "-m", "runs.cartpole", *args], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    run_dir = Path(proc.stdout.strip().splitlines()[-1].removeprefix("results: "))
    assert "bonus0.5" in run_dir.name
    rows = read_trials(run_dir / "trials.csv")
    for row in rows[1:]:
        assert float(row["aleatoric"]) > 0 and float(row["epistemic"]) >= 0
        assert float(row["heldout_nll"]) == float(row["heldout_nll"])  # a number, not NaN
        assert row["eval_return"] != ""
        assert int(row["env_steps"]) == 12 * int(row["trial"]) + 12  # eval data is not kept
