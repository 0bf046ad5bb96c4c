"""The benchmark command: its shapes and FLOP counts follow the planner's configuration, its
bound is timed on exactly those shapes, and bad input is one line (timings are not asserted:
the machine is shared; the figures come from running it)."""
import subprocess
import sys

import pytest
import torch

from runs import bench
from runs.presets import get_preset


def test_ensemble_shape_is_the_members_batched_layers():
    preset = bench.apply_overrides(get_preset("cartpole", "fast"),
                                   bench.Overrides(members=7, hidden=(200,) * 4))
    shape = bench.network_shape("ensemble", preset, 6, 4)
    assert shape.groups == 7
    assert shape.layers == ((6, 200), (200, 200), (200, 200), (200, 200), (200, 8))
    assert shape.flops(10) == 2 * 10 * (6 * 200 + 3 * 200 * 200 + 200 * 8)
    assert shape.swished() == [(0, 6, 200), (1, 200, 200), (2, 200, 200), (3, 200, 200)]
    assert shape.layer_dtype(4, torch.bfloat16) == torch.bfloat16  # no float32 tail
    assert len(preset.ensemble.weight_decays) == 5 and len(preset.epinet.weight_decays) == 5


def test_epinet_shape_adds_learnable_and_prior_heads_to_one_base():
    preset = get_preset("cartpole", "fast")
    cfg = preset.epinet
    shape = bench.network_shape("epinet", preset, 6, 4)
    head_in = 6 + cfg.hidden[-1] + cfg.index_dim
    head = bench.mlp_layers([head_in, *cfg.epinet_hidden, 4 * cfg.index_dim])
    assert shape.groups == 1
    base = bench.mlp_layers([6, *cfg.hidden, 8])
    assert shape.layers == tuple(base + head + head)
    swished = [(k, *shape.layers[k]) for k in range(len(shape.layers))
               if k not in (len(base) - 1, len(base) + len(head) - 1, len(shape.layers) - 1)]
    assert shape.swished() == swished  # no swish on any output layer
    # the heads multiply in float32 when the base plans in bfloat16
    assert [shape.layer_dtype(k, torch.bfloat16) for k in range(len(shape.layers))] == (
        [torch.bfloat16] * len(base) + [torch.float32] * 2 * len(head))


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
    shape = bench.NetworkShape(3, ((5, 16), (16, 4)))
    assert bench.matmul_bound_seconds(shape, 30, torch.bfloat16, repeats=1) > 0
    assert set(seen) == {((3, 10, 5), (3, 5, 16), torch.bfloat16),
                         ((3, 10, 16), (3, 16, 4), torch.bfloat16)}


def test_floor_times_swish_on_each_hidden_output(monkeypatch):
    seen = []
    real = bench.F.silu

    def spy(h, inplace=False):
        seen.append((tuple(h.shape), h.dtype, inplace))
        return real(h, inplace=inplace)

    monkeypatch.setattr(bench.F, "silu", spy)
    shape = bench.NetworkShape(3, ((5, 16), (16, 12), (12, 4)), float32_tail=2)
    assert bench.swish_seconds(shape, 30, torch.bfloat16, repeats=1) > 0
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
                                          (["--bonus", "nan"], "'nan' must be finite")])
def test_bad_input_is_one_line_and_exit_2(args, needle):
    proc = subprocess.run([sys.executable, "-m", "runs.bench", "--models", "ensemble", *args],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and needle in proc.stderr and len(proc.stderr.splitlines()) == 1
