"""Several epinets, each its own base network, as one dynamics model with index (base, z)."""
import dataclasses

import numpy as np
import pytest
import torch

from bridge import EpinetDynamics, EpinetEnsemble
from epinet_jax import EpinetConfig
from pets_torch.dynamics import DynamicsModel, balanced_assignment
from pets_torch.ensemble import EnsembleConfig, ProbabilisticEnsemble
from pets_torch.uncertainty import measure

CONFIG = EpinetConfig(hidden=(16, 16), weight_decays=(1e-4,) * 3, epochs=2, max_train_steps=40,
                      num_bases=3)


def _data(n: int = 300, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
    y = np.stack([np.sin(2 * x[:, 0]), x[:, 1] * x[:, 2]], 1) + 0.05 * rng.standard_normal((n, 2))
    return torch.from_numpy(x), torch.from_numpy(y.astype(np.float32))


@pytest.fixture(scope="module")
def model() -> EpinetEnsemble:
    m = EpinetEnsemble(3, 2, CONFIG, seed=0)
    m.fit(*_data(), torch.Generator().manual_seed(0))
    return m


def test_it_is_a_dynamics_model_of_independent_bases(model):
    assert isinstance(model, DynamicsModel)
    x, _ = _data(50, seed=1)
    z = torch.zeros(50, CONFIG.index_dim)
    means = [base.predict(x, z)[0] for base in model.bases]
    # own initial weights and own bootstrap: the bases differ
    assert not torch.allclose(means[0], means[1], atol=1e-3)
    with pytest.raises(ValueError, match="num_bases=3: several bases are an EpinetEnsemble"):
        EpinetDynamics(3, 2, CONFIG)
    with pytest.raises(ValueError, match="needs >= 2"):
        EpinetEnsemble(3, 2, EpinetConfig(hidden=(16, 16), weight_decays=(0,) * 3))


def test_each_particle_is_predicted_by_its_own_base_in_any_row_order(model):
    gen = torch.Generator().manual_seed(3)
    index = model.sample_index(4, 6, gen)
    # every base serves P / B particles of every candidate
    assert (torch.bincount(index.bases.view(4, 6)[2], minlength=3) == 2).all()
    x = torch.randn(24, 3, generator=gen)
    mean, logvar = model.predict(x, index)
    for b, base in enumerate(model.bases):
        rows = index.bases == b
        want_mean, want_logvar = base.predict(x[rows], index.z[rows])
        assert torch.allclose(mean[rows], want_mean) and torch.allclose(logvar[rows], want_logvar)
    order, grouped = model.group(index)
    assert bool((grouped.bases[1:] >= grouped.bases[:-1]).all())
    assert index.counts is None and grouped.counts == (8, 8, 8)
    g_mean, g_logvar = model.predict(x[order], grouped)
    assert torch.allclose(g_mean, mean[order]) and torch.allclose(g_logvar, logvar[order])
    # sorted rows without counts take the gathering path and agree
    unmarked = dataclasses.replace(grouped, counts=None)
    u_mean, u_logvar = model.predict(x[order], unmarked)
    assert torch.allclose(u_mean, g_mean) and torch.allclose(u_logvar, g_logvar)
    with pytest.raises(ValueError, match="multiple of num_bases=3"):
        model.sample_index(4, 5, gen)


def test_the_bases_are_drawn_as_the_ensembles_members(model):
    """One balanced assignment for both ensembles (:func:`pets_torch.dynamics.
    balanced_assignment`): at one seed the epinet ensemble's bases are the members a
    probabilistic ensemble of as many members draws, then each particle's ``z`` from the
    stream after them; the same draw as before the two shared it."""
    index = model.sample_index(2, 6, torch.Generator().manual_seed(7))
    assert index.bases.tolist() == [0, 2, 2, 0, 1, 1, 0, 1, 2, 0, 1, 2]
    ensemble = ProbabilisticEnsemble(3, 2, EnsembleConfig(num_members=3, hidden=(8,),
                                                          weight_decays=(0.0, 0.0)),
                                     torch.Generator().manual_seed(0))
    members = ensemble.sample_index(2, 6, torch.Generator().manual_seed(7)).members
    assert torch.equal(index.bases, members)
    gen = torch.Generator().manual_seed(7)
    assert torch.equal(balanced_assignment(2, 6, 3, gen), index.bases)
    assert torch.equal(model.bases[0].sample_index(2, 6, gen), index.z)


def test_all_indices_are_every_bases_samples_in_turn(model):
    x, y = _data(40, seed=2)
    mean, logvar = model.predict_all(x, 7, torch.Generator().manual_seed(4))
    assert mean.shape == logvar.shape == (6, 40, 2)  # 7 // 3 = 2 samples of each base
    first, _ = model.bases[0].predict_all(x, 2, torch.Generator().manual_seed(4))
    assert torch.allclose(mean[:2], first)
    m = measure(model, x, y, 7, torch.Generator().manual_seed(4))
    max_lv, min_lv = model.logvar_bounds()
    assert max_lv.shape == min_lv.shape == (3, 2)
    assert m.bound_gap == pytest.approx(float((max_lv - min_lv).min()))
    assert 0.0 <= m.at_bound <= 1.0 and m.epistemic > 0


def test_state_round_trip_predicts_the_same_through_another_planning_dtype(model):
    """As one epinet's (tests/test_bridge.py): a run moved to a CPU without bfloat16 matmuls
    resumes planning in float32 (``--resume --dtype``); the learned state is float32 either way,
    so a state that went through a bfloat16 model comes back bit for bit."""
    half = EpinetEnsemble(3, 2, dataclasses.replace(CONFIG, planning_dtype="bfloat16"), seed=9)
    half.set_state(model.get_state())
    other = EpinetEnsemble(3, 2, CONFIG, seed=9)
    other.set_state(half.get_state())
    x, _ = _data(12, seed=5)
    index = model.sample_index(2, 6, torch.Generator().manual_seed(6))
    for a, b, c in zip(model.predict(x, index), other.predict(x, index), half.predict(x, index)):
        assert torch.equal(a, b)
        torch.testing.assert_close(c, a, rtol=0.05, atol=0.05)
    with pytest.raises(ValueError, match=r"config differs from this model's: num_bases=3 "
                                         r"\(this model: 2\)$"):
        EpinetEnsemble(3, 2, dataclasses.replace(CONFIG, num_bases=2)).set_state(
            model.get_state())


@pytest.mark.slow
def test_the_epinets_model_runs_from_the_command_line(tmp_path):
    """``--model epinets``: a registered model of its own, five bases on cartpole, whose run
    directory names it and whose config holds the bases it planned with."""
    import json
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "runs.cartpole", "--model", "epinets", "--trials", "1",
         "--episode-length", "25", "--population", "20", "--horizon", "5", "--epochs", "2",
         "--no-progress", "--no-tensorboard", "--threads", "1", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    [run] = list(tmp_path.glob("cartpole-epinets-*"))
    config = json.loads((run / "config.json").read_text())
    assert config["model"] == "epinets" and config["model_config"]["num_bases"] == 5
    rows = (run / "trials.csv").read_text().splitlines()
    header, last = rows[0].split(","), rows[-1].split(",")
    assert len(rows) == 3 and float(last[header.index("epistemic")]) > 0
