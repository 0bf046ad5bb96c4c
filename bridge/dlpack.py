"""Zero-copy torch <-> jax conversion through DLPack, with the traps of docs/design.md section 8 handled.

What crosses without a copy: a contiguous tensor whose data pointer is 64-byte aligned, in a dtype
jax represents exactly (float32, float16, bfloat16, int8/16/32, uint8, bool, complex64), on CPU or
on a CUDA device jax also sees. Torch's allocator returns 64-byte-aligned storage, so whole tensors
and row slices starting at a multiple of 64 bytes share memory; a view starting elsewhere (say
``t[1:]`` of a ``[M, 3]`` float32 tensor, offset 12 bytes) is silently copied by jax, or refused
with ``require_zero_copy=True``. jax-allocated buffers are 64-byte aligned, so jax -> torch always
shares memory.

Sharing memory means aliasing: writing into a torch tensor after handing it to jax changes the
"immutable" jax array (and vice versa). Hand a tensor over, then leave it alone until jax is done.
"""
from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from dataclasses import dataclass

import jax
import torch

try:  # jax's own from_dlpack costs ~40 us on CPU, mostly a raised-and-caught stream query
    from jax._src.lib import _jax as _jaxlib
    from jax._src.lib import jaxlib_extension_version as _jaxlib_version
except ImportError:  # pragma: no cover - layout of jax internals changed
    _jaxlib, _jaxlib_version = None, 0

_EXACT_DTYPES = frozenset({
    torch.float32, torch.float16, torch.bfloat16, torch.int8, torch.int16, torch.int32,
    torch.uint8, torch.bool, torch.complex64,
})
"""dtypes jax holds exactly with x64 off (its default)."""

_NARROWING = {torch.float64: torch.float32, torch.int64: torch.int32,
              torch.complex128: torch.complex64}
"""64-bit dtypes jax would silently narrow; crossing them needs ``allow_cast=True``."""

_ALIGNMENT = 64
"""Bytes; jax's CPU client copies DLPack buffers whose data pointer is not a multiple of this."""


@functools.cache
def jax_device_for(device: torch.device) -> jax.Device:
    """The jax device holding the same memory as torch ``device`` (``cpu`` or ``cuda:i``)."""
    if device.type == "cpu":
        return jax.devices("cpu")[0]
    if device.type == "cuda":
        try:
            gpus = jax.devices("gpu")
        except RuntimeError as err:
            raise RuntimeError(
                f"torch device {device} has no jax counterpart: jax has no GPU backend here "
                f"({err}); use CPU tensors or install a CUDA build of jaxlib") from None
        index = 0 if device.index is None else device.index
        if index >= len(gpus):
            raise RuntimeError(f"torch device {device} has no jax counterpart: jax sees {gpus}")
        return gpus[index]
    raise RuntimeError(f"torch device type {device.type!r} cannot cross to jax (cpu or cuda only)")


@dataclass(frozen=True)
class Crossing:
    """One conversion seen by :func:`watch_crossings`."""

    direction: str
    """``torch->jax`` or ``jax->torch``."""
    source: str
    """Device of the input, in torch's spelling (``cpu``, ``cuda:0``)."""
    target: str
    """Device of the output, in torch's spelling."""
    shared: bool
    """Whether the output's data pointer is the input's: no copy at all."""


_watchers: list[list[Crossing]] = []
"""The record lists of the :func:`watch_crossings` blocks now open (empty: nothing recorded)."""


@contextlib.contextmanager
def watch_crossings() -> Iterator[list[Crossing]]:
    """Record every :func:`torch_to_jax` and :func:`jax_to_torch` call made in the block, in
    order, into the list it yields: the check that planning on a GPU keeps its arrays there."""
    seen: list[Crossing] = []
    _watchers.append(seen)
    try:
        yield seen
    finally:
        _watchers.remove(seen)


def _jax_device_name(a: jax.Array) -> str:
    """The torch spelling of the device holding single-device array ``a``."""
    d = next(iter(a.devices()))
    return "cpu" if d.platform == "cpu" else f"cuda:{d.id}"


def _note(direction: str, t: torch.Tensor, a: jax.Array) -> None:
    record = Crossing(direction, str(t.device), _jax_device_name(a),
                      a.unsafe_buffer_pointer() == t.data_ptr())
    for seen in _watchers:
        seen.append(record)


def torch_to_jax(t: torch.Tensor, *, allow_cast: bool = False,
                 require_zero_copy: bool = False) -> jax.Array:
    """Torch tensor -> jax array on the matching device, sharing memory when possible.

    Detaches ``requires_grad`` tensors (a view: no copy), makes non-contiguous tensors contiguous
    (one copy, then shared), refuses 64-bit dtypes unless ``allow_cast`` (then casts explicitly:
    float64 -> float32, int64 -> int32, complex128 -> complex64). ``require_zero_copy`` turns every
    would-be copy (non-contiguous, unaligned, cast) into a ``ValueError``.
    """
    a = _torch_to_jax(t, allow_cast, require_zero_copy)
    if _watchers:
        _note("torch->jax", t, a)
    return a


def _torch_to_jax(t: torch.Tensor, allow_cast: bool, require_zero_copy: bool) -> jax.Array:
    if not isinstance(t, torch.Tensor):
        raise TypeError(f"torch_to_jax expects a torch.Tensor, got {type(t).__name__}")
    if t.requires_grad:
        t = t.detach()
    dtype = t.dtype
    if dtype not in _EXACT_DTYPES:
        narrow = _NARROWING.get(dtype)
        if narrow is None:
            raise TypeError(f"torch dtype {dtype} cannot cross to jax")
        if not allow_cast or require_zero_copy:
            raise TypeError(
                f"torch dtype {dtype} would be narrowed to {narrow} by jax; "
                f"cast it first or pass allow_cast=True")
        t = t.to(narrow)
    if t.is_conj() or t.is_neg():
        t = t.resolve_conj().resolve_neg()
    if not t.is_contiguous():
        if require_zero_copy:
            raise ValueError(f"tensor of shape {tuple(t.shape)} and strides {t.stride()} is not "
                             "contiguous; crossing it needs a copy")
        t = t.contiguous()
    if t.device.type != "cpu":
        jax_device_for(t.device)  # clear error when jax cannot see this device
        return jax.dlpack.from_dlpack(t)  # the public path negotiates CUDA streams
    if require_zero_copy and t.data_ptr() % _ALIGNMENT:
        raise ValueError(f"tensor data at {t.data_ptr():#x} is not {_ALIGNMENT}-byte aligned; "
                         "jax would copy it")
    if _FAST_CPU:
        return _jaxlib.dlpack_managed_tensor_to_buffer(
            t.__dlpack__(stream=None), jax_device_for(t.device), None, None, _DL_CPU)
    return jax.dlpack.from_dlpack(t)


_DL_CPU = 1
"""DLPack's device type code for host memory."""


def _fast_cpu_path_works() -> bool:
    # The hot path calls the jaxlib routine behind jax.dlpack.from_dlpack directly (CPU has no
    # streams; our dtypes need no canonicalisation). Use it only if it behaves like the public API.
    if _jaxlib is None or _jaxlib_version < 467:
        return False
    try:
        probe = torch.arange(16, dtype=torch.float32)
        arr = _jaxlib.dlpack_managed_tensor_to_buffer(
            probe.__dlpack__(stream=None), jax.devices("cpu")[0], None, None, _DL_CPU)
        return (isinstance(arr, jax.Array) and arr.dtype == jax.numpy.float32
                and arr.unsafe_buffer_pointer() == probe.data_ptr()
                and bool((jax.numpy.asarray(arr) == jax.numpy.arange(16.0)).all()))
    except Exception:  # noqa: BLE001 - any failure just means "use the public API"
        return False


_FAST_CPU = _fast_cpu_path_works()


def jax_to_torch(a: jax.Array) -> torch.Tensor:
    """jax array (single device) -> torch tensor on the same device, sharing memory.

    Waits for the array to be computed (DLPack's only synchronisation).
    """
    if not isinstance(a, jax.Array):
        raise TypeError(f"jax_to_torch expects a jax.Array, got {type(a).__name__}")
    t = torch.from_dlpack(a)
    if _watchers:
        _note("jax->torch", t, a)
    return t
