"""A hand-vectorised AVX-512 bf16 swish (``swish_avx512.c``, built here with ``gcc -O3
-march=native``) against torch's in-place ``silu_``: whether all 65,536 bf16 inputs give the
same bits, and ms per hidden layer on a fast-preset and a large-configuration layer (each call
first copies the input back; the copy is timed alone too). One thread, best of 7 rounds.
Needs gcc and a CPU with AVX512-BF16. Run beside nothing else (``swish_avx512.sh``)."""
import ctypes
import pathlib
import subprocess
import tempfile
import time

import torch
import torch.nn.functional as F

torch.set_num_threads(1)
source = pathlib.Path(__file__).with_name("swish_avx512.c")
lib_path = pathlib.Path(tempfile.mkdtemp()) / "libswish.so"
subprocess.run(["gcc", "-O3", "-march=native", "-shared", "-fPIC", "-o", str(lib_path),
                str(source), "-lm"], check=True)
lib = ctypes.CDLL(str(lib_path))
lib.swish_bf16.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_int]


def kernel(t: torch.Tensor, use_rcp: int) -> torch.Tensor:
    lib.swish_bf16(t.data_ptr(), t.numel(), use_rcp)
    return t


every = torch.arange(0, 65536, dtype=torch.int32).to(torch.int16).view(torch.bfloat16)
exact = F.silu(every)
nan = torch.isnan(exact.float())
for use_rcp in (0, 1):
    mine = kernel(every.clone(), use_rcp)
    differ = (mine.view(torch.int16) != exact.view(torch.int16)) & ~nan
    nan_differ = int((torch.isnan(mine.float()) != nan).sum())
    largest = every.float()[differ].abs().max().item() if differ.any() else 0.0
    print(f"{'reciprocal' if use_rcp else 'division'}: {int(differ.sum())} of 65536 bf16 inputs "
          f"differ from silu (largest |x| among them {largest:.3g}), {nan_differ} differ in NaN")


def best_ms(f, reps: int = 20, rounds: int = 7) -> float:
    for _ in range(3):
        f()
    best = float("inf")
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(reps):
            f()
        best = min(best, (time.perf_counter() - start) / reps * 1e3)
    return best


for shape in [(5, 200, 200), (7, 1050, 200)]:
    h = (torch.randn(*shape, generator=torch.Generator().manual_seed(0)) * 3).to(torch.bfloat16)
    work = torch.empty_like(h)
    times = {"copy": best_ms(lambda: work.copy_(h)),
             "copy+silu_": best_ms(lambda: F.silu(work.copy_(h), inplace=True)),
             "copy+kernel": best_ms(lambda: kernel(work.copy_(h), 0)),
             "copy+kernel (reciprocal)": best_ms(lambda: kernel(work.copy_(h), 1))}
    print(shape, "  ".join(f"{k} {v:.3f}" for k, v in times.items()), flush=True)
