"""Which planning dtype a device runs fast: the fast presets ask for bfloat16 matmuls, which pay
only where the hardware multiplies bfloat16 itself.

On a CPU without AMX or AVX512-BF16 (an AVX2-only AMD EPYC, say), torch emulates bfloat16
matmuls: reacher3d's fast ensemble planned at 22.1 s per action in bfloat16 against 1.2 s in
float32 on one such core (docs/benchmarks.md, "Planning dtype by CPU"). :func:`planning_dtype`
falls back to float32 there.
"""
from __future__ import annotations

import torch

DTYPES = ("float32", "bfloat16")
"""The planning dtypes the models take (their configs' ``planning_dtype``)."""


def native_bfloat16(device: str) -> bool:
    """Whether ``device`` multiplies bfloat16 matrices in hardware: a CUDA GPU that supports
    bfloat16, or a CPU with AMX tiles or AVX512-BF16 (as torch's own dispatch sees it)."""
    if device.startswith("cuda"):
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    cpu = torch.cpu
    # private probes (torch >= 2.3); a torch without them gets the safe answer, float32
    checks = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
    return any(getattr(cpu, name, lambda: False)() for name in checks)


def planning_dtype(preferred: str, device: str) -> str:
    """``preferred`` (one of :data:`DTYPES`), or float32 where ``preferred`` is bfloat16 and
    ``device`` has no native bfloat16 matmuls (:func:`native_bfloat16`)."""
    if preferred not in DTYPES:
        raise ValueError(f"planning dtype '{preferred}' is not one of {', '.join(DTYPES)}")
    if preferred == "bfloat16" and not native_bfloat16(device):
        return "float32"
    return preferred
