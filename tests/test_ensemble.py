"""ProbabilisticEnsemble: shapes, batched == looped, fitting a known noisy function, bounds."""
from dataclasses import replace

import pytest
import torch
import torch.nn.functional as F

from pets_torch.dynamics import DynamicsModel, balanced_assignment
from pets_torch.ensemble import EnsembleConfig, ProbabilisticEnsemble

SMALL = EnsembleConfig(num_members=5, hidden=(32, 32), weight_decays=(1e-5, 1e-5, 1e-5))


def _model(cfg=SMALL, in_dim=3, out_dim=2, seed=0):
    return ProbabilisticEnsemble(in_dim, out_dim, cfg, torch.Generator().manual_seed(seed))


def test_shapes_and_protocol():
    m = _model()
    assert isinstance(m, DynamicsModel)
    g = torch.Generator().manual_seed(1)
    x = torch.randn(7 * 10, 3)
    idx = m.sample_index(7, 10, g)
    mean, logvar = m.predict(x, idx)
    assert mean.shape == logvar.shape == (70, 2)
    allm, alllv = m.predict_all(x)
    assert allm.shape == alllv.shape == (5, 70, 2)
    em, elv = m.predict_expectation(x)
    assert em.shape == elv.shape == (70, 2)
    torch.testing.assert_close(em, allm.mean(0))
    # the grouping permutation sorts by member, stably, and its inverse undoes it
    assert torch.equal(idx.order, torch.argsort(idx.members, stable=True))
    assert torch.equal(idx.order[idx.inverse], torch.arange(70))
    assert torch.equal(idx.inverse, torch.argsort(idx.order))


def test_members_are_a_random_balanced_assignment():
    """Each candidate's P particles are a permutation of P / B copies of every member
    (:func:`pets_torch.dynamics.balanced_assignment`), the same draw for a seed as ever."""
    idx = _model().sample_index(2, 10, torch.Generator().manual_seed(7))
    assert idx.members.tolist() == [0, 3, 2, 4, 2, 0, 3, 1, 1, 4, 3, 4, 1, 1, 2, 2, 0, 3, 0, 4]
    assert torch.equal(idx.members, balanced_assignment(2, 10, 5, torch.Generator().manual_seed(7)))
    for candidate in idx.members.view(2, 10):
        assert torch.bincount(candidate, minlength=5).tolist() == [2] * 5
    with pytest.raises(ValueError, match="^num_particles=7 must be a multiple of num_groups=5$"):
        balanced_assignment(2, 7, 5, torch.Generator())


def test_batched_forward_equals_loop_over_members():
    m = _model()
    m.normalizer.fit(torch.randn(100, 3) * 3 + 1)
    x = torch.randn(5, 11, 3)
    mean, logvar = m.forward(x)
    for b in range(5):
        h = m.normalizer(x[b])
        for i, (w, bias) in enumerate(zip(m.weights, m.biases)):
            h = h @ w[b] + bias[b]
            if i < len(m.weights) - 1:
                h = h * torch.sigmoid(h)
        mu, raw = h[:, :2], h[:, 2:]
        lv = m.max_logvar[0] - F.softplus(m.max_logvar[0] - raw)
        lv = m.min_logvar[0] + F.softplus(lv - m.min_logvar[0])
        torch.testing.assert_close(mean[b], mu, rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(logvar[b], lv, rtol=1e-5, atol=1e-5)


def test_predict_routes_each_row_to_its_member():
    m = _model()
    g = torch.Generator().manual_seed(3)
    x = torch.randn(4 * 5, 3)
    idx = m.sample_index(4, 5, g)
    mean, _ = m.predict(x, idx)
    allm, _ = m.predict_all(x)
    expected = allm[idx.members, torch.arange(20)]
    torch.testing.assert_close(mean, expected)


def test_fits_noisy_sine_and_learns_the_noise_level():
    """y = sin(2x) + N(0, 0.1^2): the mean fits and the predicted variance is near 0.01."""
    g = torch.Generator().manual_seed(0)
    x = torch.rand(1000, 1, generator=g) * 4 - 2
    y = torch.sin(2 * x) + 0.1 * torch.randn(1000, 1, generator=g)
    cfg = EnsembleConfig(num_members=3, hidden=(64, 64), weight_decays=(1e-5,) * 3, epochs=1,
                         batch_size=100, learning_rate=3e-3)
    m = _model(cfg, in_dim=1, out_dim=1)
    first = m.fit(x, y, g).train_loss
    for _ in range(60):
        last = m.fit(x, y, g).train_loss
    assert last < first - 1.0
    xt = torch.linspace(-1.8, 1.8, 200).unsqueeze(1)
    mean, logvar = m.predict_all(xt)
    assert float(((mean.mean(0) - torch.sin(2 * xt)) ** 2).mean()) < 0.003
    var = float(logvar.exp().mean())
    assert 0.005 < var < 0.02, var


def test_logvar_bounds_hold():
    m = _model()
    with torch.no_grad():
        m.weights[-1].mul_(1e3)  # push raw log-variance far out of range
    with torch.no_grad():
        mean, logvar = m.forward(torch.randn(5, 50, 3) * 10)
    # Soft bounds: the outer softplus may overshoot the max by log(1 + e^-(max - min)) ~ 3e-5.
    assert float(logvar.max()) <= 0.5 + 1e-4
    assert float(logvar.min()) >= -10.0 - 1e-4
    assert float(logvar.max()) > 0.4 and float(logvar.min()) < -9.9  # both bounds were reached


def _sine(rows: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(rows, 1, generator=g) * 6 - 3
    return x, torch.sin(x) + 0.1 * torch.randn(rows, 1, generator=g)


def test_holdout_error_falls_on_learnable_data_and_matches_the_planner():
    # A holdout judged on stale weights stopped such a fit early at MSE 0.42 (no holdout: 0.04).
    x, y = _sine(2000, 0)
    cfg = EnsembleConfig(num_members=2, hidden=(32, 32), weight_decays=(0.0, 0.0, 0.0),
                         epochs=40, holdout_fraction=0.2, patience=5)
    model = _model(cfg, in_dim=1, out_dim=1)
    report = model.fit(x, y, torch.Generator().manual_seed(1))
    assert report.epochs >= 10 and report.holdout_mse < 0.05  # noise floor 0.01
    assert report.steps == report.epochs * 50 or report.epochs < 40
    # the planner's cached weights are the fitted ones, not a mid-fit copy
    torch.testing.assert_close(model.predict_all(x)[0], model.forward(x.expand(2, -1, -1))[0],
                               atol=1e-5, rtol=1e-5)
    assert _model().fit(torch.randn(50, 3), torch.randn(50, 2), torch.Generator()).holdout_mse is None


def test_early_stopping_fires_on_a_model_that_overfits():
    g = torch.Generator().manual_seed(0)
    x, y = torch.randn(60, 3, generator=g), torch.randn(60, 2, generator=g)  # pure noise
    cfg = EnsembleConfig(num_members=2, hidden=(256, 256), weight_decays=(0.0, 0.0, 0.0),
                         epochs=300, holdout_fraction=0.3, patience=3, learning_rate=3e-3)
    report = _model(cfg).fit(x, y, g)
    assert report.epochs < 300
    assert report.holdout_mse is not None and report.holdout_mse < 2.0


def test_max_train_steps_caps_the_fit():
    x, y = _sine(640, 0)
    cfg = EnsembleConfig(num_members=2, hidden=(8,), weight_decays=(0.0, 0.0), epochs=10,
                         max_train_steps=35)
    report = _model(cfg, in_dim=1, out_dim=1).fit(x, y, torch.Generator().manual_seed(0))
    assert report.steps == 35 and report.epochs == 2  # 20 batches per epoch
    uncapped = _model(replace(cfg, max_train_steps=None), in_dim=1, out_dim=1)
    assert uncapped.fit(x, y, torch.Generator().manual_seed(0)).steps == 200
    with pytest.raises(ValueError, match="max_train_steps=0"):
        EnsembleConfig(max_train_steps=0)


def test_bfloat16_inference_close_to_float32():
    m32 = _model()
    m16 = _model(EnsembleConfig(**{**SMALL.__dict__, "planning_dtype": "bfloat16"}))
    m16.load_state_dict(m32.state_dict())
    x = torch.randn(5, 64, 3)
    a, _ = m32._infer(x)
    b, _ = m16._infer(x)
    assert float((a - b).abs().max()) < 0.05 * float(a.abs().max()) + 1e-3


@pytest.mark.parametrize("dtype", ["float32", "bfloat16"])
def test_reused_activations_give_the_fresh_passes_values_and_never_alias(dtype):
    m = _model(replace(SMALL, planning_dtype=dtype))
    m.normalizer.fit(torch.randn(100, 3) * 2)
    fresh = m._infer_cache  # built on the first call below
    shapes = [(5, 40), (5, 7), (5, 40)]
    inputs = [torch.randn(b, n, 3, generator=torch.Generator().manual_seed(n)) for b, n in shapes]
    outs = [m._infer(x) for x in inputs]
    ws, bs = m._infer_cache
    assert fresh is None and len(m._scratch) == 2  # one set of buffers per shape
    for x, (mean, logvar) in zip(inputs, outs):
        # bfloat16 standardises the inputs first; float32 has the normaliser folded in
        x = x if dtype == "float32" else m.normalizer(x)
        h = m._mlp(x.to(ws[0].dtype), ws, bs)  # no scratch: fresh tensors, out-of-place swish
        want_mean, want_logvar = m._head(h.float())
        assert torch.equal(mean, want_mean) and torch.equal(logvar, want_logvar)
    # a later pass of the same shape leaves the first pass's results alone
    first = [t.clone() for t in outs[0]]
    m._infer(torch.randn(5, 40, 3))
    assert all(torch.equal(a, b) for a, b in zip(first, outs[0]))
    with torch.inference_mode():  # buffers made outside inference mode serve inside it, too
        assert torch.equal(m._infer(inputs[1])[0], outs[1][0])


def test_scratch_keeps_a_bounded_number_of_shapes():
    from pets_torch.ensemble import SCRATCH_SHAPES

    m = _model()
    for n in range(1, SCRATCH_SHAPES + 4):
        m._infer(torch.randn(5, n, 3))
    assert len(m._scratch) == SCRATCH_SHAPES
    assert min(rows for _, rows, _ in m._scratch) == 4  # the oldest went first


def test_subset_predicts_as_its_members_did():
    m = _model()
    g = torch.Generator().manual_seed(3)
    m.fit(torch.randn(64, 3, generator=g) * 2 + 1, torch.randn(64, 2, generator=g), g)
    x = torch.randn(20, 3, generator=g)
    full_mean, full_logvar = m.predict_all(x)
    two = m.subset(2)
    assert two.num_members == 2 and two.config.hidden == m.config.hidden
    mean, logvar = two.predict_all(x)
    # equal up to the batched kernel's blocking, which can follow the number of members
    torch.testing.assert_close(mean, full_mean[:2], rtol=0, atol=1e-6)
    torch.testing.assert_close(logvar, full_logvar[:2], rtol=0, atol=1e-6)
    two.weights[0].data.zero_()  # copies, not views: the full ensemble is untouched
    assert torch.equal(m.predict_all(x)[0], full_mean)
    for bad in (0, 6):
        with pytest.raises(ValueError, match=f"num_members={bad} must be in 1..5"):
            m.subset(bad)


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="weight_decays"):
        EnsembleConfig(hidden=(10, 10), weight_decays=(1.0,))
    with pytest.raises(ValueError, match="planning_dtype"):
        EnsembleConfig(planning_dtype="float16")
    with pytest.raises(ValueError, match="multiple"):
        _model().sample_index(2, 7, torch.Generator())


def test_bfloat16_planning_keeps_its_accuracy_for_inputs_far_from_zero():
    # Inputs whose mean is 100x their spread (pusher's object coordinates reach 141x): a first
    # layer with the normaliser folded in would round x at its raw scale in bfloat16.
    gen = torch.Generator().manual_seed(0)
    x = 100.0 + torch.randn(2000, 4, generator=gen)
    y = torch.sin(x - 100.0)
    configs = {dtype: EnsembleConfig(num_members=2, hidden=(64, 64), weight_decays=(0, 0, 0),
                                     max_train_steps=300, planning_dtype=dtype)
               for dtype in ("float32", "bfloat16")}
    models = {d: ProbabilisticEnsemble(4, 4, c, torch.Generator().manual_seed(1))
              for d, c in configs.items()}
    for m in models.values():
        m.fit(x, y, torch.Generator().manual_seed(2))
    ref, _ = models["float32"].predict_all(x[:500])
    got, _ = models["bfloat16"].predict_all(x[:500])
    error = float(((got - ref).abs() / y.std(0)).mean())
    assert error < 0.02
