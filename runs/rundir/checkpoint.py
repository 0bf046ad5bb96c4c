"""A run's ``checkpoint.pt``: saved and loaded so that loading one runs no code. It holds only
tensors, numbers, strings, lists and dicts, which torch's weights-only unpickler loads without
calling anything else. torch is imported only inside these functions."""
from __future__ import annotations

import io
import re
import zipfile
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from runs.rundir.atomic import write_file
from runs.rundir.errors import RunFileError

if TYPE_CHECKING:
    import torch

PLAIN = "tensors, numbers, strings, lists and dicts"
"""What a checkpoint may hold, in words."""
CONVERT = "python -m runs.convert_checkpoint"
"""The command that turns a trusted checkpoint of an older version into one of today's."""


def impurity(value: Any, where: str = "") -> str | None:
    """Where in ``value`` the first thing other than tensors, numbers, strings, None, lists,
    tuples and dicts (of string or integer keys) is, as ``model.params[2]: ndarray``; None when
    there is none. These are what torch's weights-only unpickler rebuilds without running code."""
    import torch

    if type(value) in (dict, OrderedDict):
        for key, item in value.items():
            if type(key) not in (str, int):
                return f"{where or 'the top level'}: a key of type {type(key).__name__}"
            found = impurity(item, f"{where}.{key}" if where else str(key))
            if found is not None:
                return found
        return None
    if type(value) in (list, tuple):
        for i, item in enumerate(value):
            found = impurity(item, f"{where}[{i}]")
            if found is not None:
                return found
        return None
    if type(value) in (torch.Tensor, bool, int, float, str, type(None)):
        return None
    return f"{where or 'the top level'}: {type(value).__module__}.{type(value).__qualname__}"


def save_checkpoint(state: dict[str, Any], path: Path) -> None:
    """Write ``state`` to ``path`` (:func:`write_file`: a kill during the save leaves the
    previous checkpoint intact); TypeError, before writing, if it holds anything but
    :data:`PLAIN`."""
    import torch

    found = impurity(state)
    if found is not None:
        raise TypeError(f"a checkpoint holds {PLAIN} only, so that loading one runs no code; "
                        f"this one holds {found}")
    data = io.BytesIO()
    torch.save(state, data)
    write_file(path, data.getvalue())


def buffer_size(checkpoint: Mapping[str, Any]) -> int | None:
    """How many transitions a checkpoint's replay buffer holds; None if it does not say."""
    buffer = checkpoint.get("buffer")
    obs = buffer.get("obs") if isinstance(buffer, dict) else None
    shape = getattr(obs, "shape", None)
    return int(shape[0]) if shape else None


def load_checkpoint(path: Path, map_location: torch.device | str | None = None) -> dict[str, Any]:
    """The checkpoint in ``path``, loaded by torch's weights-only unpickler: nothing in the file
    runs. :class:`RunFileError` for a file that holds anything but :data:`PLAIN` (the message
    says how to convert a trusted one of an older version), or that is not a checkpoint."""
    import torch

    try:
        with open(path, "rb") as f:
            archive = zipfile.is_zipfile(f)
    except OSError as err:
        raise RunFileError(f"{path}: cannot read it ({err.strerror or err})") from None
    if not archive:  # cut short (the zip's directory is at its end), or not a checkpoint at all
        raise RunFileError(f"{path}: not a readable checkpoint (not the zip archive torch.save "
                           "writes: cut short, or another file)")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # noqa: BLE001 - pickle, zip and EOF errors of a damaged file
        refused = re.search(r"GLOBAL ([\w.]+)", str(err))
        if refused is None:
            raise RunFileError(f"{path}: not a readable checkpoint ({type(err).__name__})") from None
        raise RunFileError(
            f"{path}: refused: it holds an object of {refused.group(1)}, and a checkpoint holds "
            f"{PLAIN} only (loading anything else can run code); if it is a checkpoint of an "
            f"older version from a source you trust, convert it: {CONVERT} {path.parent} "
            "--trust") from None
    if not isinstance(state, dict):
        raise RunFileError(f"{path}: not a checkpoint (it holds a {type(state).__name__})")
    return state
