"""The benchmark command: its shapes and FLOP counts follow the planner's configuration, its
bound is timed on exactly those shapes, and bad input is one line (timings are not asserted:
the machine is shared; the figures come from running it)."""
import subprocess
import sys
from types import SimpleNamespace

import pytest
import torch

from pets_torch.loop import Streams
from runs import bench
from runs.launch.presets import get_preset, make_model


def _model(name: str, preset, in_dim: int = 6, out_dim: int = 4):
    task = SimpleNamespace(model_in_dim=in_dim, model_out_dim=out_dim)
    return make_model(name, task, preset, Streams.from_seed(0), "cpu")


def test_ensemble_shape_is_the_members_batched_layers():
    preset = bench.apply_overrides(get_preset("cartpole", "fast"),
                                   bench.Overrides(members=7, hidden=(200,) * 4, dtype="bfloat16"))
    model = _model("ensemble", preset)
    assert model.planning_mlps() == [(7, (6, 200, 200, 200, 200, 8), "bfloat16")]
    shape = bench.network_shape(model)
    assert shape.groups == 7
    assert shape.layers == ((6, 200), (200, 200), (200, 200), (200, 200), (200, 8))
    assert shape.layers == tuple(tuple(w.shape[1:]) for w in model.weights)  # the real weights
    assert shape.flops(10) == 2 * 10 * (6 * 200 + 3 * 200 * 200 + 200 * 8)
    assert shape.swished() == [(0, 6, 200), (1, 200, 200), (2, 200, 200), (3, 200, 200)]
    assert [shape.layer_dtype(k) for k in range(5)] == [torch.bfloat16] * 5
    assert len(preset.ensemble.weight_decays) == 5 and len(preset.epinet.weight_decays) == 5


def test_epinet_shape_adds_learnable_and_prior_heads_to_one_base():
    preset = bench.apply_overrides(get_preset("cartpole", "fast"),
                                   bench.Overrides(hidden=(16, 16), dtype="bfloat16"))
    model = _model("epinet", preset)
    cfg = preset.epinet
    assert (cfg.index_dim, cfg.epinet_hidden, cfg.prior_sees_index) == (8, (15, 15), False)
    shape = bench.network_shape(model)
    assert shape.groups == 1
    # base [6, 16, 16, 8]; epinet on [x (6), h (16), z (8)]; the prior on [x, h] only
    assert shape.layers == ((6, 16), (16, 16), (16, 8),
                            (30, 15), (15, 15), (15, 32),
                            (22, 15), (15, 15), (15, 32))
    params, state = model.params
    weights = [leaves.get("w", leaves.get("w_in")) for tree in (params["base"], params["epinet"],
                                                              state.prior)
               for leaves in tree.values() if "w" in leaves or "w_in" in leaves]
    assert shape.layers == tuple(w.shape for w in weights)  # the real weights, in order
    assert shape.swished() == [(k, *shape.layers[k]) for k in (0, 1, 3, 4, 6, 7)]
    # the heads multiply in float32 when the base plans in bfloat16
    assert [shape.layer_dtype(k) for k in range(9)] == [torch.bfloat16] * 3 + [torch.float32] * 6


def test_network_seconds_times_the_public_predict_on_grouped_rows(monkeypatch):
    model = _model("ensemble", bench.apply_overrides(get_preset("cartpole", "fast"),
                                                     bench.Overrides(members=3, hidden=(8,))))
    seen = []
    real = model.predict

    def spy(x, index):
        seen.append((tuple(x.shape), index.order is None, torch.is_inference_mode_enabled()))
        return real(x, index)

    monkeypatch.setattr(model, "predict", spy)
    assert bench.network_seconds(model, 12) > 0
    assert set(seen) == {((12, 6), True, True)} and len(seen) == 5 + 30  # warmup + repeats


def test_overrides_reach_the_planner_and_every_iteration_runs():
    o = bench.Overrides(population=350, particles=21, horizon=15, iterations=5,
                        propagation="ts1", dtype="float32", optimizer="icem")
    p = bench.apply_overrides(get_preset("cartpole", "fast"), o).planner
    assert (p.cem.population, p.cem.elites, p.num_particles, p.horizon, p.cem.iterations) == (
        350, 35, 21, 15, 5)
    assert p.propagation == "ts1" and p.cem.min_variance == 0.0 and p.cem.optimizer == "icem"


def test_bound_is_timed_on_the_given_shapes(monkeypatch):
    seen = []
    real = torch.bmm

    def spy(a, w, out=None):
        seen.append((tuple(a.shape), tuple(w.shape), a.dtype))
        return real(a, w, out=out)

    monkeypatch.setattr(torch, "bmm", spy)
    shape = bench.NetworkShape(3, ((5, 16), (16, 4)), dtypes=("bfloat16", "bfloat16"))
    assert bench.matmul_bound_seconds(shape, 30, repeats=1) > 0
    assert set(seen) == {((3, 10, 5), (3, 5, 16), torch.bfloat16),
                         ((3, 10, 16), (3, 16, 4), torch.bfloat16)}


def test_floor_times_swish_on_each_hidden_output(monkeypatch):
    seen = []
    real = bench.F.silu

    def spy(h, inplace=False):
        seen.append((tuple(h.shape), h.dtype, inplace))
        return real(h, inplace=inplace)

    monkeypatch.setattr(bench.F, "silu", spy)
    shape = bench.NetworkShape(3, ((5, 16), (16, 12), (12, 4)),
                               dtypes=("bfloat16", "float32", "float32"))
    assert bench.swish_seconds(shape, 30, repeats=1) > 0
    assert set(seen) == {((3, 10, 16), torch.bfloat16, True), ((3, 10, 12), torch.float32, True)}
    r = bench.BenchResult(ms_per_action=30.0, network_ms=20.0, bound_ms=10.0, swish_ms=5.0,
                          gflop_per_action=1.0, dtype="float32")
    assert (r.floor_ms, r.over_floor, r.over_bound) == (15.0, 2.0, 3.0)


@pytest.mark.parametrize("args, needle", [(["--models", "mlp"], "model 'mlp' is not one of"),
                                          (["--preset", "slow"], "invalid choice: 'slow'"),
                                          (["--task", "pong"], "invalid choice: 'pong'"),
                                          (["--particles", "7"], "num_particles=7 must be a multiple"),
                                          (["--members", "0"], "--members: 0 must be >= 1"),
                                          (["--hidden", "200,0"], "'200,0' must list widths >= 1"),
                                          (["--repeats", "0"], "--repeats: 0 must be >= 1"),
                                          (["--bonus", "nan"], "'nan' must be finite"),
                                          (["--device", "tpu"], "invalid choice: 'tpu'")])
def test_bad_input_is_one_line_and_exit_2(args, needle):
    proc = subprocess.run([sys.executable, "-m", "runs.bench", "--models", "ensemble", *args],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and needle in proc.stderr and len(proc.stderr.splitlines()) == 1


def test_median_seconds_counts_a_share_of_each_synchronised_sample(monkeypatch):
    clock = [0.0]
    calls = {"fn": 0, "sync": 0}
    monkeypatch.setattr(bench.time, "perf_counter", lambda: clock[0])

    def fn():
        calls["fn"] += 1
        clock[0] += 0.5 if calls["fn"] % 2 else 1.5  # alternating call costs: mean 1.0

    def sync():
        calls["sync"] += 1
        clock[0] += 0.25  # the wait before the clock starts and after the last call counts

    s = bench.median_seconds(fn, warmup=2, repeats=3, sync=sync, inner=4)
    assert calls == {"fn": 2 + 3 * 4, "sync": 2 * 3}
    assert s == (4 * 1.0 + 0.25) / 4  # one sync (the closing one) inside each timed sample


def test_synchronizer_is_torch_cuda_synchronize_only_on_cuda(monkeypatch):
    seen = []
    monkeypatch.setattr(torch.cuda, "synchronize", lambda device=None: seen.append(device))
    bench.synchronizer("cpu")()
    assert seen == []
    bench.synchronizer("cuda")()
    assert seen == ["cuda"]
    assert bench._inner("cpu") == 1 and bench._inner("cuda") == bench.GPU_INNER


def test_check_device_names_the_bad_value_and_the_choices():
    bench.check_device("cpu")
    with pytest.raises(ValueError, match=r"--device 'tpu' is not one of cpu, cuda"):
        bench.check_device("tpu")
    assert bench.default_device() == ("cuda" if torch.cuda.is_available() else "cpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a CUDA device")
def test_device_cuda_without_a_gpu_is_one_line_and_exit_2():
    proc = subprocess.run([sys.executable, "-m", "runs.bench", "--device", "cuda"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.splitlines() == [
        f"python -m runs.bench: error: --device cuda: torch {torch.__version__} sees no CUDA "
        "device here; use --device cpu"]


def test_check_bridge_counts_shared_copied_and_host_crossings():
    import jax
    import numpy as np

    from bridge import jax_to_torch, torch_to_jax

    def act():
        a = torch_to_jax(torch.randn(8, 4))
        jax_to_torch(a + a)  # two zero-copy crossings (``a * 2`` would transfer the 2)
        torch_to_jax(torch.randn(4, 8).t())  # non-contiguous: copied first

    c = bench.check_bridge(act, "cpu")
    assert (c.crossings, c.shared, c.host, c.devices, c.transfer_error) == (3, 2, 0, ("cpu",), "")
    assert not c.clean and c.summary() == "3 crossings per action on cpu: 2 zero-copy, 0 through host memory"
    # a model meant for a GPU whose arrays cross in host memory: every crossing counts
    on_gpu = bench.check_bridge(lambda: jax_to_torch(torch_to_jax(torch.randn(8, 4))), "cuda")
    assert (on_gpu.crossings, on_gpu.shared, on_gpu.host) == (2, 2, 2) and not on_gpu.clean
    # a numpy array handed to jitted code is an implicit host-to-device transfer
    implicit = bench.check_bridge(lambda: jax.jit(lambda v: v * 2)(np.ones(3, np.float32)), "cpu")
    assert implicit.crossings == 0 and "host-to-device" in implicit.transfer_error
    assert not implicit.clean


@pytest.mark.slow
def test_epinet_bench_on_cpu_reports_every_crossing_zero_copy():
    preset = bench.bench_preset("cartpole", "fast", bench.Overrides(
        hidden=(16, 16), population=8, particles=5, horizon=2, iterations=1, dtype="float32"),
        "cpu")
    r = bench.bench("epinet", "cartpole", preset, repeats=1, warmup=1, device="cpu")
    b = r.bridge
    assert r.device == "cpu" and r.dtype == "float32" and r.ms_per_action > 0 and r.bound_ms > 0
    # the same crossings at every step of every iteration, all sharing memory
    steps = preset.planner.horizon * preset.planner.cem.iterations
    assert b.crossings > 0 and b.crossings % steps == 0 and b.shared == b.crossings
    assert (b.host, b.devices, b.transfer_error, b.clean) == (0, ("cpu",), "", True)


def test_a_models_timing_is_three_short_lines():
    r = bench.BenchResult(ms_per_action=300.0, network_ms=240.0, bound_ms=100.0, swish_ms=50.0,
                          gflop_per_action=12.345, dtype="bfloat16")
    text = bench.result_lines("ensemble", 1, r)
    assert text.splitlines() == [
        "  ensemble: 300.0 ms per action, 12.35 GFLOP, 1 thread, bfloat16",
        "           bound 100.0 ms (the planner takes 3.00x it), floor 150.0 ms (2.00x)",
        "           network 240.0 ms; 20% of the time outside it"]
    assert max(len(line) for line in text.splitlines()) <= 90
