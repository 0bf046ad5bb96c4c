"""One hidden layer's matmul, bias and swish three ways, on the planner's shapes: ``baddbmm`` +
in-place ``silu_`` (the planner's), per-member ``addmm`` + ``silu_``, and oneDNN's linear with
a fused swish post-op (``torch.ops.mkldnn._linear_pointwise``, weights plain and prepacked).
Min of 3 rounds, ms per call. ``python docs/bench/swish_fused.py THREADS``."""
import sys
import time

import torch
import torch.nn.functional as F

torch.set_num_threads(int(sys.argv[1]) if len(sys.argv) > 1 else 1)


def per_call_ms(f, n):
    f()
    f()
    start = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - start) / n * 1e3


CONFIGS = [("large fp32", torch.float32, 7, 1050, 200, 200, 20),
           ("large bf16", torch.bfloat16, 7, 1050, 200, 200, 20),
           ("fast bf16", torch.bfloat16, 5, 200, 200, 200, 100),
           ("fast fp32", torch.float32, 5, 200, 200, 200, 100)]
for name, dt, B, n, i, o, reps in CONFIGS:
    g = torch.Generator().manual_seed(0)
    h = torch.randn(B, n, i, generator=g).to(dt)
    w = (torch.randn(B, i, o, generator=g) * 0.07).to(dt)
    b = torch.randn(B, 1, o, generator=g).to(dt)
    out = torch.empty(B, n, o, dtype=dt)
    wt = [w[k].t().contiguous() for k in range(B)]
    bb = [b[k, 0].contiguous() for k in range(B)]
    hs, outs = [h[k] for k in range(B)], [out[k] for k in range(B)]
    packed = [torch.ops.mkldnn._reorder_linear_weight(wt[k], n) if dt == torch.bfloat16 else wt[k]
              for k in range(B)]
    variants = {
        "baddbmm+silu_": lambda: F.silu(torch.baddbmm(b, h, w, out=out), inplace=True),
        "bmm only": lambda: torch.bmm(h, w, out=out),
        "addmm per member+silu_": lambda: [F.silu(torch.addmm(bb[k], hs[k], w[k], out=outs[k]), inplace=True)
                                           for k in range(B)],
        "onednn fused swish": lambda: [torch.ops.mkldnn._linear_pointwise(hs[k], wt[k], bb[k], "swish", [], "")
                                       for k in range(B)],
        "onednn fused swish, prepacked": lambda: [
            torch.ops.mkldnn._linear_pointwise(hs[k], packed[k], bb[k], "swish", [], "") for k in range(B)],
    }
    times = {k: min(per_call_ms(f, reps) for _ in range(3)) for k, f in variants.items()}
    ref = F.silu(torch.baddbmm(b, h, w)).float()
    fused = torch.stack(variants["onednn fused swish, prepacked"]()).float()
    print(name, " | ".join(f"{k} {v:.3f}" for k, v in times.items()),
          f"| max |fused - planner's| {float((ref - fused).abs().max()):.3g}", flush=True)
