"""The JSON files of a run directory and of a record, read as data that may come from anyone:
parsed as JSON and checked for the shape their readers need; and the bytes they are written as."""
from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any, cast

from runs.rundir.errors import RunFileError


def json_bytes(value: Any, indent: int | None = None) -> bytes:
    """``value`` as the run directory's JSON files hold it (a newline after an indented one)."""
    text = json.dumps(jsonable(value), indent=indent)
    return (text + "\n" if indent is not None else text).encode()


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


def jsonable(obj: Any) -> Any:
    """``obj`` with its dataclasses turned into dicts and tuples into lists: what ``json`` writes."""
    if is_dataclass(obj):
        return {k: jsonable(v) for k, v in asdict(cast(Any, obj)).items()}  # an instance, not a class
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    return obj


def argv_bytes(argv: Sequence[str]) -> bytes:
    """The contents of ``argv.json`` holding the command line ``argv``."""
    return json_bytes(list(argv))


def _json_type(value: Any) -> str:
    return {dict: "object", list: "list", str: "string", bool: "boolean",
            type(None): "null"}.get(type(value), "number")
