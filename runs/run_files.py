"""The files of run directories and records, read as data that may come from anyone.

Run directories are passed around (to replay a model, to score it on other data, to continue
it), so nothing read from one may run code here: the JSON files are parsed as JSON and checked
for the shape their readers need, and ``checkpoint.pt`` holds only tensors, numbers, strings,
lists and dicts, which torch's weights-only unpickler loads without calling anything else.
Every problem is a :class:`RunFileError` whose message is one line naming the file; the
command lines print it and exit 2.

This module owns writing ``checkpoint.pt`` too (:func:`save_checkpoint`), so a run cannot
write a checkpoint that the readers would refuse. torch is imported only by the checkpoint
functions: the record tools read JSON without it.
"""
from __future__ import annotations

import json
import os
import re
import zipfile
from collections import OrderedDict
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import torch

PLAIN = "tensors, numbers, strings, lists and dicts"
"""What a checkpoint may hold, in words."""
CONVERT = "python -m runs.convert_checkpoint"
"""The command that turns a trusted checkpoint of an older version into one of today's."""


class RunFileError(ValueError):
    """A file of a run directory or record that is missing, malformed, or holds what it must
    not; the message is one line naming the file."""


def read_json(path: Path, kind: type = dict) -> Any:
    """The JSON value in ``path``, which must be a ``kind`` (``dict`` or ``list``);
    :class:`RunFileError` for a missing, unreadable or malformed file."""
    try:
        value = json.loads(Path(path).read_bytes())
    except OSError as err:
        raise RunFileError(f"{path}: cannot read it ({err.strerror or err})") from None
    except json.JSONDecodeError as err:
        raise RunFileError(f"{path}: not valid JSON ({err.msg} at line {err.lineno} "
                           f"column {err.colno})") from None
    except UnicodeDecodeError:
        raise RunFileError(f"{path}: not valid JSON (not UTF-8 text)") from None
    except RecursionError:  # a crafted file nested deeper than the parser's stack
        raise RunFileError(f"{path}: not valid JSON (nested too deeply)") from None
    if not isinstance(value, kind):
        raise RunFileError(f"{path}: holds a JSON {_json_type(value)} where a JSON "
                           f"{_json_type(kind())} belongs")
    return value


def read_argv(path: Path) -> list[str]:
    """A saved command line (``argv.json``, ``compare_argv.json``): a JSON list of strings."""
    argv = read_json(path, list)
    if not all(isinstance(a, str) for a in argv):
        raise RunFileError(f"{path}: not a command line (a JSON list of strings)")
    return argv


def read_config(path: Path) -> dict[str, Any]:
    """A run's ``config.json``: a JSON object naming its task and env."""
    config = read_json(path, dict)
    for key in ("task", "env_id"):
        if not isinstance(config.get(key), str):
            raise RunFileError(f"{path}: not a run's config (no \"{key}\")")
    return config


def _json_type(value: Any) -> str:
    return {dict: "object", list: "list", str: "string", bool: "boolean",
            type(None): "null"}.get(type(value), "number")


# --- checkpoint.pt ------------------------------------------------------------------------------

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
    """Write ``state`` to ``path`` (a temporary file, then renamed: a kill during the save leaves
    the previous checkpoint intact); TypeError, before writing, if it holds anything but
    :data:`PLAIN`."""
    import torch

    found = impurity(state)
    if found is not None:
        raise TypeError(f"a checkpoint holds {PLAIN} only, so that loading one runs no code; "
                        f"this one holds {found}")
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path, map_location: "torch.device | str | None" = None) -> dict[str, Any]:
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
