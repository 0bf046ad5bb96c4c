"""The torch <-> jax bridge: DLPack conversion and EpinetDynamics behind the DynamicsModel protocol."""
from __future__ import annotations

import dataclasses
import pickle

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import torch

from bridge import EpinetDynamics, jax_to_torch, torch_to_jax
from epinet_jax import EpinetConfig
from pets_torch.dynamics import DynamicsModel, FitReport

# ---------------------------------------------------------------------------------------------
# DLPack conversion


def test_contiguous_float32_is_zero_copy_both_ways():
    t = torch.randn(64, 5)
    a = torch_to_jax(t)
    assert a.unsafe_buffer_pointer() == t.data_ptr()
    assert a.dtype == jnp.float32 and a.shape == (64, 5)
    back = jax_to_torch(a)
    assert back.data_ptr() == t.data_ptr()
    j = jnp.arange(12.0, dtype=jnp.float32).reshape(3, 4) * 2
    tj = jax_to_torch(j)
    assert tj.data_ptr() == j.unsafe_buffer_pointer()
    np.testing.assert_array_equal(tj.numpy(), np.asarray(j))


def test_round_trip_equality():
    for t in (torch.randn(7, 3), torch.arange(10, dtype=torch.int32), torch.rand(4) > 0.5,
              torch.randn(2, 3, dtype=torch.bfloat16), torch.zeros(0, 4)):
        back = jax_to_torch(torch_to_jax(t))
        assert back.dtype == t.dtype and back.shape == t.shape
        assert torch.equal(back, t)


def test_transposed_tensor_is_copied_contiguous():
    base = torch.randn(4, 6)
    t = base.t()
    a = torch_to_jax(t)
    np.testing.assert_array_equal(np.asarray(a), t.numpy())
    assert a.unsafe_buffer_pointer() != base.data_ptr()
    with pytest.raises(ValueError, match="not contiguous"):
        torch_to_jax(t, require_zero_copy=True)


def test_sliced_tensors():
    base = torch.randn(10, 16)
    rows = base[2:]  # contiguous, starts 128 bytes in: still 64-byte aligned, shared
    a = torch_to_jax(rows)
    assert a.unsafe_buffer_pointer() == rows.data_ptr()
    cols = base[:, ::2]  # strided: jax alone would raise; we copy
    np.testing.assert_array_equal(np.asarray(torch_to_jax(cols)), cols.numpy())
    narrow = torch.randn(10, 3)[1:]  # contiguous but 12 bytes in: jax silently copies
    assert narrow.data_ptr() % 64
    b = torch_to_jax(narrow)
    assert b.unsafe_buffer_pointer() != narrow.data_ptr()
    np.testing.assert_array_equal(np.asarray(b), narrow.numpy())
    with pytest.raises(ValueError, match="64-byte aligned"):
        torch_to_jax(narrow, require_zero_copy=True)


def test_float64_refused_unless_cast_allowed():
    t = torch.randn(3, 2, dtype=torch.float64)
    with pytest.raises(TypeError, match="torch.float64"):
        torch_to_jax(t)
    a = torch_to_jax(t, allow_cast=True)
    assert a.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(a), t.numpy(), rtol=1e-6)
    with pytest.raises(TypeError, match="torch.int64"):
        torch_to_jax(torch.arange(3))
    assert torch_to_jax(torch.arange(3), allow_cast=True).dtype == jnp.int32


def test_unsupported_dtype_and_type_errors():
    with pytest.raises(TypeError, match="cannot cross"):
        torch_to_jax(torch.zeros(3, dtype=torch.uint32))
    with pytest.raises(TypeError, match="torch.Tensor"):
        torch_to_jax(np.zeros(3))
    with pytest.raises(TypeError, match="jax.Array"):
        jax_to_torch(torch.zeros(3))


def test_requires_grad_tensor_is_detached_and_shared():
    t = torch.randn(8, 4, requires_grad=True)
    a = torch_to_jax(t)
    assert a.unsafe_buffer_pointer() == t.data_ptr()
    assert t.requires_grad  # the caller's tensor is untouched


def test_jax_result_is_ready_when_torch_sees_it():
    big = jnp.asarray(np.random.default_rng(0).normal(size=(600, 600)).astype(np.float32))
    f = jax.jit(lambda m: jnp.tanh(m @ m @ m).sum(axis=0))
    expected = np.asarray(f(big))
    np.testing.assert_array_equal(jax_to_torch(f(big)).numpy(), expected)


def test_watch_crossings_records_device_and_sharing_of_each_conversion():
    from bridge.dlpack import Crossing, watch_crossings

    t = torch.randn(16, 4)
    torch_to_jax(t)  # outside the block: not recorded
    with watch_crossings() as outer:
        a = torch_to_jax(t)
        with watch_crossings() as inner:
            jax_to_torch(a)
            torch_to_jax(torch.randn(10, 3)[1:])  # 12 bytes in: jax copies it
    assert inner == [Crossing("jax->torch", "cpu", "cpu", True),
                     Crossing("torch->jax", "cpu", "cpu", False)]
    assert outer == [Crossing("torch->jax", "cpu", "cpu", True), *inner]
    torch_to_jax(t)
    assert len(outer) == 3  # closed blocks record nothing more


def _jax_sees_a_gpu() -> bool:
    try:
        return bool(jax.devices("gpu"))
    except RuntimeError:
        return False


# The CUDA tests: named test_cuda_* so that ``pytest -k cuda`` (tools/gpu_check.py) selects them.
needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
needs_jax_gpu = pytest.mark.skipif(not (torch.cuda.is_available() and _jax_sees_a_gpu()),
                                   reason="needs a CUDA device that torch and jax both see")


@needs_cuda
def test_cuda_tensor_stays_on_gpu_zero_copy():
    t = torch.randn(32, 4, device="cuda")
    try:
        jax.devices("gpu")
    except RuntimeError:
        with pytest.raises(RuntimeError, match="no GPU backend"):
            torch_to_jax(t)
        return
    a = torch_to_jax(t)
    assert a.devices().pop().platform == "gpu"
    assert a.unsafe_buffer_pointer() == t.data_ptr()
    back = jax_to_torch(a * 2)
    assert back.device.type == "cuda"
    torch.testing.assert_close(back, t * 2)


@needs_jax_gpu
def test_cuda_bfloat16_and_row_slices_cross_zero_copy():
    from bridge.dlpack import watch_crossings

    base = torch.randn(64, 32, device="cuda")
    with watch_crossings() as seen:
        for t in (base.to(torch.bfloat16), base[16:]):
            a = torch_to_jax(t, require_zero_copy=True)
            assert a.dtype == (jnp.bfloat16 if t.dtype == torch.bfloat16 else jnp.float32)
            assert a.shape == tuple(t.shape)
            np.testing.assert_array_equal(np.asarray(a.astype(jnp.float32)),
                                          t.float().cpu().numpy())
    assert [(c.source, c.target, c.shared) for c in seen] == [("cuda:0", "cuda:0", True)] * 2


@needs_jax_gpu
def test_cuda_jax_reads_what_a_torch_side_stream_just_wrote():
    # torch queues the matmul asynchronously on its own stream; DLPack's stream handshake must
    # make jax wait for it, or jax reads the buffer before it is written
    m = torch.randn(2048, 2048, device="cuda")
    side = torch.cuda.Stream()
    with torch.cuda.stream(side):
        for _ in range(3):
            m = torch.tanh(m @ m / 2048)
        expected_sum = m.sum(dim=0)  # queued on the side stream too
        a = torch_to_jax(m)
        got = jnp.sum(a, axis=0)
        side.synchronize()
    torch.testing.assert_close(jax_to_torch(got), expected_sum, rtol=1e-3, atol=1e-3)


@needs_jax_gpu
def test_cuda_torch_reads_what_jax_just_computed():
    big = jax.device_put(jnp.asarray(np.random.default_rng(0).normal(size=(2048, 2048)),
                                     dtype=jnp.float32), jax.devices("gpu")[0])
    f = jax.jit(lambda m: jnp.tanh(m @ m / 2048) @ m)
    expected = np.asarray(f(big))
    back = jax_to_torch(f(big))  # still running when handed over
    assert back.device.type == "cuda"
    np.testing.assert_allclose(back.cpu().numpy(), expected, rtol=1e-4, atol=1e-4)


# ---------------------------------------------------------------------------------------------
# EpinetDynamics

SMALL = EpinetConfig(hidden=(32, 32), weight_decays=(1e-4, 2.5e-4, 5e-4), index_dim=4,
                     epinet_hidden=(8,), num_index_samples=4, epochs=40, batch_size=32,
                     learning_rate=3e-3)


def _pendulum_data(m: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Inputs ``[theta, omega, action]`` -> delta of ``[theta, omega]`` over one 0.05 s step."""
    x = torch.rand(m, 3, generator=generator) * torch.tensor([6.0, 8.0, 4.0]) - \
        torch.tensor([3.0, 4.0, 2.0])
    theta, omega, act = x.unbind(1)
    omega_next = omega + 0.05 * (-9.8 * torch.sin(theta) + act)
    delta = torch.stack([0.05 * omega_next, omega_next - omega], dim=1)
    return x, delta + 0.005 * torch.randn(m, 2, generator=generator)


@pytest.fixture(scope="module")
def fitted():
    g = torch.Generator().manual_seed(0)
    x, y = _pendulum_data(800, g)
    model = EpinetDynamics(3, 2, SMALL, seed=0, device="cpu")
    first = model.fit(x[:400], y[:400], g)
    second = model.fit(x, y, g)
    return model, x, y, first, second


def test_is_a_dynamics_model(fitted):
    model = fitted[0]
    assert isinstance(model, DynamicsModel)
    assert (model.in_dim, model.out_dim, model.index_dim) == (3, 2, 4)


def test_fit_learns_the_dynamics(fitted):
    model, x, y, first, second = fitted
    assert isinstance(first, FitReport) and first.epochs == SMALL.epochs
    assert first.holdout_mse is None and first.seconds > 0
    assert second.train_loss < first.train_loss
    g = torch.Generator().manual_seed(1)
    x_test, y_test = _pendulum_data(300, g)
    mean, logvar = model.predict_expectation(x_test)
    mse = torch.mean((mean - y_test) ** 2, dim=0)
    # R^2 above 0.95 per output on fresh states (measured 0.990 and 0.991)
    print("R^2", 1 - mse / y_test.var(dim=0))
    assert torch.all(mse < 0.05 * y_test.var(dim=0)), (mse, y_test.var(dim=0))


def test_predict_shapes_dtypes_device(fitted):
    model, x, *_ = fitted
    g = torch.Generator().manual_seed(2)
    z = model.sample_index(5, 4, g)
    assert z.shape == (20, 4) and z.dtype == torch.float32
    mean, logvar = model.predict(x[:20], z)
    for out in (mean, logvar):
        assert out.shape == (20, 2) and out.dtype == torch.float32
        assert out.device == model.device
    with pytest.raises(ValueError, match="index"):
        model.predict(x[:20], z[:10])
    with pytest.raises(ValueError, match="inputs"):
        model.predict(x[:20, :2], z)


def test_same_index_same_prediction(fitted):
    model, x, *_ = fitted
    z = model.sample_index(10, 2, torch.Generator().manual_seed(3))
    m1, v1 = model.predict(x[:20], z)
    m2, v2 = model.predict(x[:20].clone(), z.clone())
    assert torch.equal(m1, m2) and torch.equal(v1, v2)
    z_again = model.sample_index(10, 2, torch.Generator().manual_seed(3))
    assert torch.equal(z, z_again)
    m3, _ = model.predict(x[:20], model.sample_index(10, 2, torch.Generator().manual_seed(4)))
    assert not torch.equal(m1, m3)


DRAWN = torch.tensor([[1.5409960746765137, -0.293428897857666, -2.1787893772125244],
                      [0.5684312582015991, -1.0845223665237427, -1.3985954523086548],
                      [0.40334683656692505, 0.8380263447761536, -0.7192575931549072]])
"""The first nine N(0, 1) draws of ``torch.Generator().manual_seed(0)`` as ``[3, 3]``."""


def test_planning_uncertainty_and_bonus_indices_are_one_stream():
    model = EpinetDynamics(2, 1, EpinetConfig(hidden=(8,), weight_decays=(1e-4, 1e-4),
                                              index_dim=3))
    g = torch.Generator().manual_seed(0)
    assert torch.equal(model.sample_index(2, 1, g), DRAWN[:2])
    assert torch.equal(model.sample_index(1, 1, g), DRAWN[2:])  # the stream goes on
    x = torch.tensor([[0.5, -1.0], [2.0, 0.25]])
    per_index = torch.stack([model.predict(x, z.expand(2, 3))[0] for z in DRAWN])
    means, _ = model.predict_all(x, 3, torch.Generator().manual_seed(0))
    torch.testing.assert_close(means, per_index, rtol=1e-5, atol=1e-6)
    own = model.sample_index(2, 1, torch.Generator().manual_seed(1))
    *_, many, _ = model.predict_with_all(x, own, 3, torch.Generator().manual_seed(0))
    torch.testing.assert_close(many, per_index, rtol=1e-5, atol=1e-6)


def test_planning_mlps_are_the_parameter_shapes():
    model = EpinetDynamics(6, 4, EpinetConfig(hidden=(16, 16), weight_decays=(0.0,) * 3,
                                              planning_dtype="bfloat16"))
    assert model.planning_mlps() == [(1, (6, 16, 16, 8), "bfloat16"),
                                     (1, (30, 15, 15, 32), "float32"),
                                     (1, (22, 15, 15, 32), "float32")]
    params, state = model.planning_params
    trees = (params["base"], params["epinet"], state.prior)
    for (_, sizes, dtype), tree in zip(model.planning_mlps(), trees):
        weights = [leaves.get("w", leaves.get("w_in")) for leaves in tree.values()
                   if "w" in leaves or "w_in" in leaves]
        assert [w.shape for w in weights] == list(zip(sizes[:-1], sizes[1:]))
        assert {str(w.dtype) for w in weights} == {dtype}


def test_predict_all_equals_predict_per_index(fitted):
    model, x, *_ = fitted
    xs = x[:30]
    means, logvars = model.predict_all(xs, 6, torch.Generator().manual_seed(5))
    assert means.shape == logvars.shape == (6, 30, 2)
    assert logvars.stride(0) == 0  # one variance for every index: a broadcast view, not 6 copies
    zs = torch.randn(6, 4, generator=torch.Generator().manual_seed(5))  # the same draw
    for k in range(6):
        mean, logvar = model.predict(xs, zs[k].expand(30, 4))
        torch.testing.assert_close(means[k], mean, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(logvars[k], logvar)


def test_fit_is_deterministic_given_the_generator():
    g_data = torch.Generator().manual_seed(6)
    x, y = _pendulum_data(100, g_data)
    runs = []
    for _ in range(2):
        model = EpinetDynamics(3, 2, SMALL, seed=1)
        model.fit(x, y, torch.Generator().manual_seed(7))
        runs.append(model.predict_expectation(x)[0])
    assert torch.equal(runs[0], runs[1])


def test_checkpoint_round_trip(fitted):
    model, x, y, *_ = fitted
    blob = pickle.dumps(model.get_state())
    clone = EpinetDynamics(3, 2, SMALL, seed=123)
    z = model.sample_index(4, 5, torch.Generator().manual_seed(8))
    assert not torch.equal(clone.predict(x[:20], z)[0], model.predict(x[:20], z)[0])
    clone.set_state(pickle.loads(blob))
    assert torch.equal(clone.predict(x[:20], z)[0], model.predict(x[:20], z)[0])
    # the adam state came along: a fit from the checkpoint equals a fit from a reloaded one
    other = EpinetDynamics(3, 2, SMALL, seed=456)
    other.set_state(pickle.loads(blob))
    for m in (clone, other):
        m.fit(x[:64], y[:64], torch.Generator().manual_seed(9))
    assert torch.equal(clone.predict(x[:20], z)[0], other.predict(x[:20], z)[0])
    assert not torch.equal(clone.predict(x[:20], z)[0], model.predict(x[:20], z)[0])
    with pytest.raises(ValueError, match=r"differs from this model's: index_dim=\d+ \(this model: 5\)$"):
        EpinetDynamics(3, 2, EpinetConfig(**{**SMALL.__dict__, "index_dim": 5})).set_state(
            pickle.loads(blob))


def test_a_checkpoint_loads_into_a_model_planning_in_another_dtype(fitted):
    """A run moved to another CPU may resume in another planning dtype (``--resume --dtype``):
    the learned state is float32 either way, and the planning copy follows the new dtype."""
    model, x, *_ = fitted
    half = EpinetDynamics(3, 2, dataclasses.replace(SMALL, planning_dtype="bfloat16"), seed=1)
    half.set_state(model.get_state())
    z = model.sample_index(4, 5, torch.Generator().manual_seed(8))
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(half.params[0]),
                                                    jax.tree.leaves(model.params[0])))
    assert "bfloat16" in {str(w.dtype) for w in jax.tree.leaves(half.planning_params[0]["base"])}
    torch.testing.assert_close(half.predict(x[:20], z)[0], model.predict(x[:20], z)[0],
                               rtol=0.05, atol=0.05)


def test_bfloat16_planning_trains_the_same_and_predicts_close(fitted):
    """Training is float32 whatever the planning dtype: the same seed fits the same weights,
    and the bfloat16 planning copy predicts within bfloat16's precision of float32."""
    model = fitted[0]
    g = torch.Generator().manual_seed(0)
    x, y = _pendulum_data(800, g)  # the fixture's data and generator stream
    half = EpinetDynamics(3, 2, dataclasses.replace(SMALL, planning_dtype="bfloat16"), seed=0)
    half.fit(x[:400], y[:400], g)
    half.fit(x, y, g)
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(half.params[0]),
                                                    jax.tree.leaves(model.params[0])))
    z = model.sample_index(10, 3, torch.Generator().manual_seed(10))
    (m32, v32), (m16, v16) = model.predict(x[:30], z), half.predict(x[:30], z)
    assert not torch.equal(m32, m16)
    scale = y.abs().max(dim=0).values
    assert torch.all((m16 - m32).abs().max(dim=0).values < 0.02 * scale), (m16 - m32).abs().max()
    torch.testing.assert_close(v16, v32, rtol=0.02, atol=0.05)
    restored = EpinetDynamics(3, 2, half.config, seed=5)
    restored.set_state(half.get_state())  # the planning copy follows restored weights
    assert torch.equal(restored.predict(x[:30], z)[0], m16)


@needs_jax_gpu
def test_cuda_epinet_fits_and_predicts_on_the_gpu_like_on_the_cpu():
    """The same seed gives the same initial weights on both devices; a GPU fit and predict keep
    every array on the GPU, each crossing sharing memory; predictions agree with the CPU twin's
    to float32 matmul precision (XLA may use TF32 on the GPU)."""
    from bridge.dlpack import watch_crossings

    g = torch.Generator().manual_seed(0)
    x, y = _pendulum_data(256, g)
    gpu = EpinetDynamics(3, 2, SMALL, seed=0, device="cuda")
    cpu = EpinetDynamics(3, 2, SMALL, seed=0, device="cpu")
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(gpu.params[0]),
                                                    jax.tree.leaves(cpu.params[0])))
    z = cpu.sample_index(8, 4, torch.Generator().manual_seed(1))
    with watch_crossings() as seen:
        mean, logvar = gpu.predict(x[:32].cuda(), z.cuda())
    assert mean.device.type == logvar.device.type == "cuda" and mean.shape == (32, 2)
    assert seen and all((c.source, c.target, c.shared) == ("cuda:0", "cuda:0", True) for c in seen)
    m_cpu, v_cpu = cpu.predict(x[:32], z)
    torch.testing.assert_close(mean.cpu(), m_cpu, rtol=1e-2, atol=1e-3)
    torch.testing.assert_close(logvar.cpu(), v_cpu, rtol=1e-2, atol=1e-3)
    report = gpu.fit(x.cuda(), y.cuda(), torch.Generator(device="cuda").manual_seed(2))
    assert report.epochs == SMALL.epochs and np.isfinite(report.train_loss)
    after, _ = gpu.predict(x[:32].cuda(), z.cuda())
    assert after.device.type == "cuda" and not torch.equal(after.cpu(), mean.cpu())
