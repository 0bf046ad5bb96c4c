"""bfloat16 swish by a 65,536-entry lookup table (one entry per bf16 bit pattern, made by torch's
own bf16 ``silu``, so the values are bit-identical) against in-place ``silu_``, on a fast-preset
and a large-configuration hidden layer. Each timed call first copies the layer's input back
(so ``silu_`` never runs on its own output); the copy alone is timed too. One thread, ms per
call, 3 rounds. ``python docs/bench/swish_table.py``."""
import time

import torch
import torch.nn.functional as F

torch.set_num_threads(1)
table = F.silu(torch.arange(0, 65536, dtype=torch.int32).to(torch.int16).view(torch.bfloat16))


def per_call_us(f, n=300):
    for _ in range(5):
        f()
    start = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - start) / n * 1e6


for shape in [(5, 200, 200), (7, 1050, 200)]:
    h = (torch.randn(*shape, generator=torch.Generator().manual_seed(0)) * 2).to(torch.bfloat16)
    work, out = h.clone(), torch.empty_like(h)
    bits = torch.empty(h.numel(), dtype=torch.int64)

    def swish():
        work.copy_(h)
        F.silu(work, inplace=True)

    def copy():
        work.copy_(h)

    def lookup():
        bits.copy_(h.view(torch.int16).view(-1))
        bits.bitwise_and_(0xFFFF)
        torch.index_select(table, 0, bits, out=out.view(-1))

    lookup()
    assert torch.equal(out.view(torch.int16), F.silu(h).view(torch.int16))
    for _ in range(3):
        print(shape, "copy+silu_ %.0f us  copy %.0f us  table %.0f us"
              % (per_call_us(swish), per_call_us(copy), per_call_us(lookup)), flush=True)
