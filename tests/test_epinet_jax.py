"""epinet_jax on its own: shapes, the fixed prior, training, uncertainty that means something."""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import epinet_jax
from epinet_jax import Epinet, EpinetConfig

TINY = EpinetConfig(hidden=(16, 16), weight_decays=(1e-4, 2.5e-4, 5e-4), index_dim=4,
                    epinet_hidden=(8,), num_index_samples=4, epochs=8, batch_size=16)


def _leaves_bytes(tree) -> list[bytes]:
    return [np.asarray(leaf).tobytes() for leaf in jax.tree.leaves(tree)]


def _toy_data(m: int, in_dim: int, out_dim: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(m, in_dim)).astype(np.float32)
    w = rng.normal(size=(in_dim, out_dim)).astype(np.float32)
    return x, (np.tanh(x @ w) + 0.05 * rng.normal(size=(m, out_dim))).astype(np.float32)


@pytest.fixture(scope="module")
def tiny():
    net = Epinet(3, 2, TINY)
    params, state = net.init(jax.random.PRNGKey(0))
    return net, params, state


def test_config_checks_weight_decay_length():
    with pytest.raises(ValueError, match="weight_decays"):
        EpinetConfig(hidden=(8, 8), weight_decays=(1e-4,))


def test_shapes(tiny):
    net, params, state = tiny
    x = jnp.ones((5, 3))
    z = jnp.ones((5, TINY.index_dim))
    mean, logvar = epinet_jax.predict(net, params, state, x, z)
    assert mean.shape == logvar.shape == (5, 2) and mean.dtype == jnp.float32
    bmean, blogvar = epinet_jax.predict_base(net, params, state, x)
    assert bmean.shape == blogvar.shape == (5, 2)
    many_mean, many_logvar = epinet_jax.predict_many(net, params, state, x, jnp.ones((7, 4)))
    assert many_mean.shape == (7, 5, 2) and many_logvar.shape == (5, 2)
    assert state.prior  # the prior lives in the state, not in the trainable params
    assert not any("prior" in module for module in params["epinet"])


def test_indices_are_drawn_by_the_network_and_training_uses_them(tiny):
    net, params, state = tiny
    z = net.sample_index(jax.random.PRNGKey(0), 2)
    assert z.shape == (2, 4) and z.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(z), [
        [1.622642159461975, 2.0252647399902344, -0.4335944354534149, -0.07861734926700592],
        [0.17609089612960815, -0.9720892310142517, -0.49529874324798584, 0.49437859654426575],
    ], rtol=1e-6)
    # one training step: its S indices are the indexer's, from the second half of the split key
    x, y = _toy_data(16, 3, 2)
    key = jax.random.PRNGKey(1)
    _, _, next_key, loss = epinet_jax.train_step(
        net, params, state, epinet_jax.init_opt_state(net, params), x, y, key)
    carried, z_key = jax.random.split(key)
    expected, _ = epinet_jax.loss_fn(net, params, state, x, y,
                                     net.sample_index(z_key, TINY.num_index_samples))
    assert np.array_equal(np.asarray(next_key), np.asarray(carried))
    np.testing.assert_allclose(float(loss), float(expected), rtol=1e-5)


def test_the_index_distribution_is_defined_once_and_maps_any_array_library(tiny):
    """Training's draws are the distribution's on a JAX key; the bridge maps its torch normals
    through the same object: at N(0, I) they pass unchanged, bit for bit."""
    net, _, _ = tiny
    assert net.index == epinet_jax.IndexDistribution(TINY.index_dim)
    key = jax.random.PRNGKey(0)
    assert np.array_equal(np.asarray(net.sample_index(key, 3)),
                          np.asarray(jax.random.normal(key, (3, TINY.index_dim))))
    eps = np.array([[-1.5, 0.0, 0.25, 2.0]], np.float32)
    assert net.index.from_standard(eps).tobytes() == eps.tobytes()
    shifted = epinet_jax.IndexDistribution(4, loc=1.0, scale=0.5)
    np.testing.assert_array_equal(shifted.from_standard(eps), [[0.25, 1.0, 1.125, 2.0]])
    np.testing.assert_array_equal(np.asarray(shifted.sample(key, 3)),
                                  1.0 + 0.5 * np.asarray(jax.random.normal(key, (3, 4))))


def test_index_term_vanishes_at_zero_and_logvar_is_index_free(tiny):
    net, params, state = tiny
    x = jax.random.normal(jax.random.PRNGKey(1), (6, 3))
    z = jax.random.normal(jax.random.PRNGKey(2), (6, 4))
    mean0, logvar0 = epinet_jax.predict(net, params, state, x, jnp.zeros((6, 4)))
    bmean, blogvar = epinet_jax.predict_base(net, params, state, x)
    np.testing.assert_allclose(mean0, bmean, atol=1e-6)
    _, logvar = epinet_jax.predict(net, params, state, x, z)
    np.testing.assert_array_equal(logvar, blogvar)
    np.testing.assert_array_equal(logvar0, blogvar)
    assert float(jnp.abs(epinet_jax.predict(net, params, state, x, z)[0] - bmean).max()) > 1e-3


def test_logvar_respects_soft_bounds(tiny):
    net, params, state = tiny
    x = 100.0 * jax.random.normal(jax.random.PRNGKey(3), (50, 3))
    _, logvar = epinet_jax.predict_base(net, params, state, x)
    assert float(logvar.max()) <= TINY.max_logvar_init + 1e-6
    assert float(logvar.min()) >= TINY.min_logvar_init - 1e-6


def test_predict_many_equals_looping_predict(tiny):
    net, params, state = tiny
    x = jax.random.normal(jax.random.PRNGKey(4), (9, 3))
    zs = jax.random.normal(jax.random.PRNGKey(5), (6, 4))
    many_mean, many_logvar = epinet_jax.predict_many(net, params, state, x, zs)
    for k in range(zs.shape[0]):
        mean, logvar = epinet_jax.predict(net, params, state, x, jnp.broadcast_to(zs[k], (9, 4)))
        np.testing.assert_allclose(many_mean[k], mean, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(many_logvar, logvar, rtol=1e-6, atol=1e-6)


def test_prior_that_sees_the_index_has_the_same_interface():
    net = Epinet(3, 2, dataclasses.replace(TINY, prior_sees_index=True))
    params, state = net.init(jax.random.PRNGKey(12))
    assert state.prior["prior"]["w_in"].shape == (net.feature_dim + TINY.index_dim, 8)
    x = jax.random.normal(jax.random.PRNGKey(13), (5, 3))
    zs = jax.random.normal(jax.random.PRNGKey(14), (3, 4))
    many_mean, _ = epinet_jax.predict_many(net, params, state, x, zs)
    mean, _ = epinet_jax.predict(net, params, state, x, jnp.broadcast_to(zs[1], (5, 4)))
    np.testing.assert_allclose(many_mean[1], mean, rtol=1e-5, atol=1e-6)


def test_weight_decay_counts_base_and_learnable_weights_only(tiny):
    net, params, _ = tiny

    def filled(module: str, name: str, leaf: jax.Array) -> jax.Array:
        # base weights 1, learnable-epinet weights 2, biases and log-variance bounds 100: a
        # bias or bound counted by mistake would add at least 1e-4 * 0.5 * 2 * 100^2 = 1
        if name.startswith("w"):
            return jnp.full_like(leaf, 1.0 if module.startswith("base") else 2.0)
        return jnp.full_like(leaf, 100.0)

    params = {group: {module: {name: filled(module, name, leaf) for name, leaf in leaves.items()}
                      for module, leaves in modules.items()}
              for group, modules in params.items()}
    # By hand, sum_l wd_l * 0.5 * sum(W_l^2) for Epinet(3, 2, TINY):
    #   base 3x16, 16x16, 16x4 (mean and log-variance of 2 targets) at wd 1e-4, 2.5e-4, 5e-4:
    #     0.5 * (1e-4 * 48 + 2.5e-4 * 256 + 5e-4 * 64) = 0.0504
    #   epinet 23x8 (19 features + a 4-d index) and 8x8 (2 targets x 4 index weights) at 1e-4,
    #     weights 2: 0.5 * 1e-4 * 4 * (184 + 64) = 0.0496
    assert float(epinet_jax.weight_decay(net, params)) == pytest.approx(0.1, rel=1e-5)


def test_normaliser_guards_constant_columns():
    x = np.stack([np.arange(10.0), np.full(10, 3.0)], axis=1).astype(np.float32)
    mean, std = epinet_jax.fit_normaliser(x)
    np.testing.assert_allclose(mean, [4.5, 3.0])
    np.testing.assert_allclose(std, [np.std(np.arange(10.0)), 1.0], rtol=1e-6)


def test_a_target_that_never_varied_gets_no_index_term(tiny):
    """The reacher's goal never moves: its delta is always 0, and no index may move it."""
    np.testing.assert_allclose(epinet_jax.target_scale(np.array([[1.0, 2.0], [3.0, 2.0]])), [1.0, 0.0])
    net, params, state = tiny
    x, y = _toy_data(200, 3, 2)
    y[:, 1] = 0.0
    result = epinet_jax.fit(net, params, state, epinet_jax.init_opt_state(net, params), x, y,
                            jax.random.PRNGKey(7))
    z = jax.random.normal(jax.random.PRNGKey(8), (16, TINY.index_dim))
    many, _ = epinet_jax.predict_many(net, result.params, result.state, 3.0 * x[:20], z)
    assert float(jnp.ptp(many[:, :, 1], axis=0).max()) == 0.0  # identical for every index
    assert float(jnp.ptp(many[:, :, 0], axis=0).min()) > 0.0  # the varying target still spreads


def test_training_lowers_loss_and_never_touches_prior(tiny):
    net, params, state = tiny
    prior_before = _leaves_bytes(state.prior)
    x, y = _toy_data(400, 3, 2)
    result = epinet_jax.fit(net, params, state, epinet_jax.init_opt_state(net, params), x, y,
                            jax.random.PRNGKey(6))
    assert result.epochs == 8 and len(result.epoch_losses) == 8
    assert result.epoch_losses[-1] < result.epoch_losses[0] - 0.5
    assert result.holdout_mse is None
    assert _leaves_bytes(result.state.prior) == prior_before
    assert _leaves_bytes(state.prior) == prior_before
    np.testing.assert_allclose(result.state.input_mean, x.mean(0), atol=1e-5)
    # the optimiser state mirrors the trainable params only: the prior has no moments to update
    assert len(jax.tree.leaves(result.opt_state)) == 2 * len(jax.tree.leaves(params)) + 1


def test_same_key_same_result_and_no_retrace_when_data_grows(tiny):
    net, params, state = tiny
    x, y = _toy_data(100, 3, 2)
    opt = epinet_jax.init_opt_state(net, params)
    a = epinet_jax.fit(net, params, state, opt, x, y, jax.random.PRNGKey(7))
    b = epinet_jax.fit(net, params, state, opt, x, y, jax.random.PRNGKey(7))
    c = epinet_jax.fit(net, params, state, opt, x, y, jax.random.PRNGKey(8))
    assert _leaves_bytes(a.params) == _leaves_bytes(b.params)
    assert _leaves_bytes(a.params) != _leaves_bytes(c.params)
    compiled = epinet_jax.train_step._cache_size()
    x2, y2 = _toy_data(137, 3, 2, seed=1)  # the next "trial": more rows
    epinet_jax.fit(net, a.params, a.state, a.opt_state, x2, y2, jax.random.PRNGKey(9))
    assert epinet_jax.train_step._cache_size() == compiled


def test_holdout_early_stopping_keeps_best():
    cfg = dataclasses.replace(TINY, holdout_fraction=0.25, epochs=40, patience=2,
                              learning_rate=3e-2)
    net = Epinet(3, 2, cfg)
    params, state = net.init(jax.random.PRNGKey(10))
    x, y = _toy_data(120, 3, 2)
    result = epinet_jax.fit(net, params, state, epinet_jax.init_opt_state(net, params), x, y,
                            jax.random.PRNGKey(11))
    assert result.holdout_mse is not None and 1 <= result.epochs <= 40
    _, hold = epinet_jax.train.split_holdout(
        jax.random.split(jax.random.PRNGKey(11))[0], 120, 0.25)
    assert hold.size == 30
    mse = epinet_jax.train.holdout_mse(net, result.params, result.state, x[hold], y[hold])
    assert mse == pytest.approx(result.holdout_mse, rel=1e-5)


@pytest.fixture(scope="module")
def sine_fit():
    """1-D regression ``y = sin(3x) + N(0, 0.1^2)``, 1000 points in ``[-1, 1]`` (about 5 s)."""
    cfg = EpinetConfig(hidden=(64, 64), weight_decays=(1e-4, 2.5e-4, 5e-4), index_dim=8,
                       epinet_hidden=(15, 15), prior_scale=1.0, learning_rate=1e-3,
                       epochs=100, batch_size=100)
    net = Epinet(1, 1, cfg)
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (1000, 1)).astype(np.float32)
    y = (np.sin(3 * x) + 0.1 * rng.standard_normal((1000, 1))).astype(np.float32)
    params, state = net.init(jax.random.PRNGKey(0))
    result = epinet_jax.fit(net, params, state, epinet_jax.init_opt_state(net, params), x, y,
                            jax.random.PRNGKey(1))
    return net, result


@pytest.mark.slow
def test_epistemic_spread_grows_off_the_data(sine_fit):
    """Std over 64 indices of the mean at |x| = 3 vs inside [-1, 1]: measured ratio ~31
    (0.67 / 0.021) on CPU with these seeds."""
    net, result = sine_fit
    z = jax.random.normal(jax.random.PRNGKey(2), (64, 8))
    inside = np.linspace(-1, 1, 41, dtype=np.float32)[:, None]
    outside = np.array([[-3.0], [3.0]], np.float32)
    spread_in = float(epinet_jax.predict_many(net, result.params, result.state, inside, z)[0]
                      .std(axis=0).mean())
    spread_out = float(epinet_jax.predict_many(net, result.params, result.state, outside, z)[0]
                       .std(axis=0).min())
    print(f"epistemic std inside {spread_in:.4f}, at |x|=3 {spread_out:.4f}, "
          f"ratio {spread_out / spread_in:.1f}")
    assert spread_out >= 5.0 * spread_in


@pytest.mark.slow
def test_aleatoric_variance_tracks_noise_and_mean_fits(sine_fit):
    """Predicted variance inside the data vs the true 0.01: measured ~0.0108."""
    net, result = sine_fit
    inside = np.linspace(-0.9, 0.9, 37, dtype=np.float32)[:, None]
    mean, logvar = epinet_jax.predict_base(net, result.params, result.state, inside)
    variance = float(jnp.exp(logvar).mean())
    print(f"predicted noise variance {variance:.4f} (true 0.01)")
    assert 0.005 <= variance <= 0.02
    assert float(jnp.mean((mean - np.sin(3 * inside)) ** 2)) < 0.005


def test_zero_init_epinet_leaves_only_the_prior_at_init():
    x = jax.random.normal(jax.random.PRNGKey(1), (6, 3))
    z = jax.random.normal(jax.random.PRNGKey(2), (6, 4))
    offsets = {}
    for zero in (False, True):
        for scale in (0.0, 1.0):
            net = Epinet(3, 2, dataclasses.replace(TINY, zero_init_epinet=zero, prior_scale=scale))
            params, state = net.init(jax.random.PRNGKey(0))
            _, _, features = net.base(params, state, x)
            offsets[zero, scale] = np.asarray(net.index_term(params, state, features, z))
    np.testing.assert_array_equal(offsets[True, 0.0], 0.0)  # no learnable spread at init
    assert np.abs(offsets[False, 0.0]).max() > 1e-3  # a random learnable head adds its own
    # the prior is the same either way (same key), so with zero init it is all that is left
    np.testing.assert_allclose(offsets[True, 1.0], offsets[False, 1.0] - offsets[False, 0.0],
                               atol=1e-6)


def test_float32_base_is_the_swish_mlp_of_its_parameters(tiny):
    """``Dense`` keeps ``hk.Linear``'s parameters and, in float32, its exact ``x @ w + b``."""
    net, params, state = tiny
    x = jax.random.normal(jax.random.PRNGKey(3), (7, 3))
    layers = {name.rsplit("/", 1)[-1]: leaves for name, leaves in params["base"].items()}
    assert sorted(layers) == ["base", "layer_0", "layer_1", "layer_2"]
    h = (x - state.input_mean) / state.input_std
    for i in range(2):
        h = jax.nn.swish(h @ layers[f"layer_{i}"]["w"] + layers[f"layer_{i}"]["b"])
    out = h @ layers["layer_2"]["w"] + layers["layer_2"]["b"]
    mean, _, features = jax.jit(lambda p, s, x: net.base(p, s, x))(params, state, x)
    np.testing.assert_array_equal(mean, jax.jit(lambda o: o[:, :2])(out))
    np.testing.assert_allclose(features[:, 3:], h, rtol=1e-6, atol=1e-7)


def test_bfloat16_planning_copy_casts_only_the_base_weights(tiny):
    net, params, state = tiny
    assert epinet_jax.with_base_dtype(params, "float32") is params
    plan = epinet_jax.with_base_dtype(params, "bfloat16")
    kinds = {(path[-1].key, str(leaf.dtype))
             for path, leaf in jax.tree_util.tree_leaves_with_path(plan["base"])}
    assert kinds == {("w", "bfloat16"), ("b", "float32"), ("raw_logvar_gap", "float32"),
                     ("min_logvar", "float32")}
    assert all(leaf.dtype == jnp.float32 for leaf in jax.tree.leaves(plan["epinet"]))
    x = jax.random.normal(jax.random.PRNGKey(4), (50, 3))
    z = jax.random.normal(jax.random.PRNGKey(5), (50, TINY.index_dim))
    full, half = (epinet_jax.predict(net, p, state, x, z) for p in (params, plan))
    for a, b in zip(full, half):
        assert b.dtype == jnp.float32
        assert not np.array_equal(a, b)  # the matmuls really ran in bfloat16
        np.testing.assert_allclose(b, a, rtol=0.05, atol=0.02)  # bf16 keeps 8 bits


def test_planning_dtype_is_checked():
    with pytest.raises(ValueError, match="planning_dtype 'float16' is not one of float32, bfloat16"):
        dataclasses.replace(TINY, planning_dtype="float16")
