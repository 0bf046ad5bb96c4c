"""``python -m runs.convert_checkpoint RUN_DIR --trust``: an older version's ``checkpoint.pt``
rewritten in today's format.

Older versions pickled numpy arrays into checkpoints (the replay buffer, the epinet's weights and
adam state), which today's readers refuse, since unpickling anything but tensors, numbers,
strings, lists and dicts can run code. Converting loads the file with full pickle, so it
runs whatever the file holds: only for a checkpoint you made or got from someone you trust,
which ``--trust`` says. The numpy arrays become tensors of the same dtype and bits; the
converted file is read back with the safe loader and checked equal to the original, value by
value, before it replaces it.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from runs.argtypes import CleanParser, command, fail
from runs.rundir.checkpoint import PLAIN, impurity, load_checkpoint, save_checkpoint
from runs.rundir.errors import RunFileError
from runs.rundir.names import CHECKPOINT


def to_plain(value: Any) -> Any:
    """``value`` with numpy arrays as tensors (same dtype, same bits) and numpy scalars as
    Python numbers, in dicts, lists and tuples; anything else is left for :func:`impurity`."""
    if isinstance(value, dict):
        return {key: to_plain(item) for key, item in value.items()}
    if type(value) in (list, tuple):
        return type(value)(to_plain(item) for item in value)
    if isinstance(value, np.ndarray):
        if value.dtype.name == "bfloat16":  # ml_dtypes' bfloat16: torch has it, from_numpy not
            return torch.from_numpy(value.view(np.uint16).copy()).view(torch.bfloat16)
        return torch.from_numpy(value.copy())
    if isinstance(value, np.generic):
        return value.item()
    return value


def same(a: Any, b: Any) -> bool:
    """Whether two checkpoint trees hold the same values: the same keys and types of
    containers, arrays and tensors of equal dtype, shape and bits, equal scalars."""
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return (type(a) is type(b) and len(a) == len(b)
                and all(same(x, y) for x, y in zip(a, b)))
    a = to_plain(a)
    if isinstance(a, torch.Tensor):
        return (isinstance(b, torch.Tensor) and a.dtype == b.dtype and a.shape == b.shape
                and torch.equal(_bits(a), _bits(b)))
    return type(a) is type(b) and (a == b or (a != a and b != b))  # NaN is NaN here


def _bits(t: torch.Tensor) -> torch.Tensor:
    """A tensor's bytes, so that NaNs and signed zeros compare as what they are."""
    return t.detach().cpu().contiguous().reshape(-1).view(torch.uint8)


def convert(path: Path) -> bool:
    """Rewrite the trusted checkpoint ``path`` in today's format; False when it already is.
    RunFileError (one line) when it holds something that has no plain form."""
    try:
        load_checkpoint(path)
        return False
    except RunFileError as err:
        if "refused:" not in str(err):  # damaged, not old: conversion cannot help
            raise
    old = torch.load(path, map_location="cpu", weights_only=False)  # the user said --trust
    new = to_plain(old)
    found = impurity(new)
    if found is not None:
        raise RunFileError(f"{path}: cannot convert it: it holds {found}, which has no form "
                           f"in {PLAIN}")
    tmp = path.with_name(path.name + ".converted")
    save_checkpoint(new, tmp)
    if not same(old, load_checkpoint(tmp)):
        tmp.unlink()
        raise RunFileError(f"{path}: the converted checkpoint did not read back equal; left as "
                           "it was")
    tmp.replace(path)
    return True


def main(argv: Sequence[str] | None = None) -> bool:
    """Convert ``RUN_DIR/checkpoint.pt``; returns whether it was rewritten. Errors are one line
    and exit code 2."""
    p = CleanParser(prog="python -m runs.convert_checkpoint",
                    description=__doc__.split("\n\n")[0].replace("``", ""))
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                   help="a run directory whose checkpoint.pt an older version wrote")
    p.add_argument("--trust", action="store_true",
                   help="load the checkpoint with full pickle, which runs any code in it: "
                   "only for a file you made or got from someone you trust")
    args = p.parse_args(argv)
    path = args.run_dir / CHECKPOINT
    if not args.trust:
        p.error(f"{path}: converting loads it with full pickle, which runs any code it holds; "
                "pass --trust if you made it or got it from someone you trust")
    if not path.is_file():
        p.error(f"{args.run_dir}: no {CHECKPOINT} (not a run directory?)")
    try:
        converted = convert(path)
    except RunFileError as err:
        fail(p.prog, str(err))
    except Exception as err:  # noqa: BLE001 - the trusted pickle itself failed to load
        fail(p.prog, f"{path}: cannot load it even with full pickle ({type(err).__name__})")
    print(f"{path}: converted" if converted else f"{path}: already in today's format; left as it was")
    return converted


console = command(main)
"""The console script ``pets-convert-checkpoint``: :func:`main`, its return value kept from the exit status."""


if __name__ == "__main__":
    console()
