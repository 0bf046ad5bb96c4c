"""The benchmark command's arithmetic and its input errors (its timings are not asserted: the
machine is shared; the figures come from running it)."""
import subprocess
import sys

import pytest

from runs import bench
from runs.presets import get_preset


def test_mlp_flops_counts_two_per_multiply_add():
    assert bench.mlp_flops([5, 200, 8]) == 2 * (5 * 200 + 200 * 8)


def test_epinet_pass_adds_learnable_and_prior_heads_to_the_base():
    preset = get_preset("cartpole", "fast")
    cfg = preset.epinet
    base = bench.mlp_flops([6, *cfg.hidden, 8])
    head = bench.mlp_flops([6 + cfg.hidden[-1] + cfg.index_dim, *cfg.epinet_hidden, 4 * cfg.index_dim])
    assert bench._flops_per_pass("epinet", preset, 6, 4) == base + 2 * head
    assert bench._flops_per_pass("ensemble", preset, 6, 4) == base


def test_kernel_timings_cover_both_frameworks():
    ms = bench.mlp_kernels_ms([6, 16, 8], rows=10, repeats=3)
    assert set(ms) == {"torch float32", "torch bfloat16", "XLA float32"}
    assert all(0 < v < 1000 for v in ms.values())


@pytest.mark.parametrize("args, needle", [(["--models", "mlp"], "model 'mlp' is not one of"),
                                          (["--presets", "slow"], "preset 'slow' is not one of"),
                                          (["--task", "pong"], "invalid choice: 'pong'")])
def test_bad_input_is_one_line_and_exit_2(args, needle):
    proc = subprocess.run([sys.executable, "-m", "runs.bench", *args], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and needle in proc.stderr and len(proc.stderr.splitlines()) == 1
