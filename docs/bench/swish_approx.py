"""Two approximate swishes made of arithmetic alone, compiled by inductor into one vectorised
loop each, against torch's exact in-place ``silu_``, on a fast-preset and a large-configuration
hidden layer, bfloat16 and float32:

- ``exp``: ``x / (1 + 2^n p(f))``, the exponential range-reduced (``-x = n ln2 + f``), ``p`` its
  degree-6 Taylor polynomial and ``2^n`` built from the float's exponent bits;
- ``tanh``: ``x (1 + tanh(x/2)) / 2``, ``tanh`` by its [7/6] Pade approximant (from the
  continued fraction), the argument clamped to |t| <= 5.

Each timed call first copies the layer's input back (so no swish runs on its own output); the
copy alone is timed too. One thread, ms per call, best of 7 interleaved rounds. Also printed:
the largest difference from torch's ``silu`` in the same dtype, and the share of elements that
differ. Run beside nothing else (``docs/bench/swish_approx.sh`` pauses background runs)."""
import time

import torch
import torch.nn.functional as F

torch.set_num_threads(1)
LOG2E, LN2 = 1.4426950408889634, 0.6931471805599453


def swish_exp(x: torch.Tensor) -> torch.Tensor:
    xf = x.float()
    y = (-xf).clamp(-87.0, 87.0)
    n = torch.floor(y * LOG2E + 0.5)
    f = y - n * LN2
    p = 1.0 + f * (1.0 + f * (1 / 2 + f * (1 / 6 + f * (1 / 24 + f * (1 / 120 + f / 720)))))
    two_n = ((n.to(torch.int32) + 127) << 23).view(torch.float32)
    return x.copy_(xf / (1.0 + p * two_n))


def swish_tanh(x: torch.Tensor) -> torch.Tensor:
    xf = x.float()
    t = (0.5 * xf).clamp(-5.0, 5.0)
    s = t * t
    num = t * (135135.0 + s * (17325.0 + s * (378.0 + s)))
    den = 135135.0 + s * (62370.0 + s * (3150.0 + s * 28.0))
    return x.copy_(0.5 * xf * (1.0 + num / den))


compiled = {name: torch.compile(f, dynamic=False, fullgraph=True)
            for name, f in [("exp", swish_exp), ("tanh", swish_tanh)]}


def best_ms(calls: dict, reps: int = 20, rounds: int = 7) -> dict:
    for f in calls.values():
        for _ in range(3):
            f()
    best = dict.fromkeys(calls, float("inf"))
    for _ in range(rounds):
        for name, f in calls.items():
            start = time.perf_counter()
            for _ in range(reps):
                f()
            best[name] = min(best[name], (time.perf_counter() - start) / reps * 1e3)
    return best


for dtype in (torch.bfloat16, torch.float32):
    for shape in [(5, 200, 200), (7, 1050, 200)]:
        h = (torch.randn(*shape, generator=torch.Generator().manual_seed(0)) * 3).to(dtype)
        work = torch.empty_like(h)
        exact = F.silu(h)
        agree = []
        for name, f in compiled.items():
            diff = (f(work.copy_(h)).float() - exact.float()).abs()
            agree.append(f"{name}: max diff {diff.max().item():.2g}, "
                         f"{(diff > 0).float().mean().item():.2%} differ")
        calls = {"copy": lambda: work.copy_(h),
                 "copy+silu_": lambda: F.silu(work.copy_(h), inplace=True),
                 **{f"copy+{name}": (lambda f=f: f(work.copy_(h))) for name, f in compiled.items()}}
        times = best_ms(calls)
        print(f"{str(dtype).split('.')[-1]} {shape}: "
              + "  ".join(f"{k} {v:.3f}" for k, v in times.items()) + "  | " + "; ".join(agree),
              flush=True)
