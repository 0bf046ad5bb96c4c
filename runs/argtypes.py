"""The argparse pieces every command shares, torch-free: a parser whose errors are one line
and exit code 2, checked types whose errors name the bad value, and the check that an ``--out``
can be written (:func:`require_writable`)."""
from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

MODULE_PREFIX = "python -m runs."
"""How the documented commands begin; setup.cfg installs each as the console script
``pets-<name>`` too (``_`` written ``-``)."""


def command_name(prog: str) -> str:
    """``prog`` as the user typed the command: ``pets-cartpole`` for ``python -m
    runs.cartpole`` when this process is that console script, else ``prog`` itself."""
    if not prog.startswith(MODULE_PREFIX):
        return prog
    script = "pets-" + prog[len(MODULE_PREFIX):].replace("_", "-")
    return script if Path(sys.argv[0]).name == script else prog


def command(main: Callable[[], Any]) -> Callable[[], int | None]:
    """``main`` (a tool's ``main(argv=None)``) as a console script's function: a tool returns
    what it found to Python callers (scores, the file it wrote), and only an int it returns is
    an exit status, never a list or a bool."""
    def run() -> int | None:
        result = main()
        return result if type(result) is int else None

    return run


def fail(prog: str, message: str) -> NoReturn:
    """Stop command ``prog`` as its flag errors do: one line on stderr, exit code 2 (``prog``
    as the user typed it, :func:`command_name`)."""
    print(f"{command_name(prog)}: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def write_out(prog: str, out: Path, write: Callable[[], object]) -> None:
    """Call ``write``, which writes a command's ``--out``; a write that fails there (a full
    disk, a file in the way) stops ``prog`` in one line instead of a traceback."""
    try:
        write()
    except OSError as err:
        fail(prog, f"--out {out}: cannot write there ({err.strerror or err})")


class CleanParser(argparse.ArgumentParser):
    """argparse whose errors are one line on stderr and exit code 2 (no usage dump); its help,
    usage and errors name the console script where that is how the command was run
    (:func:`command_name`)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{command_name(self.prog)}: error: {message}\n")

    def format_usage(self) -> str:
        self.prog = command_name(self.prog)
        return super().format_usage()

    def format_help(self) -> str:
        self.prog = command_name(self.prog)
        return super().format_help()


class ToolParser(CleanParser):
    """The parser of a tool that writes files: its output flags (:meth:`add_out`) are checked
    as soon as the command line is parsed, before any work."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._outs: list[tuple[str, str, str]] = []

    def add_out(self, *names: str, kind: str = "file", **kwargs: Any) -> argparse.Action:
        """An output flag (``--out``), a path checked as soon as the command line is parsed:
        one line naming it and why unless it can be written as ``kind`` (:func:`cannot_write`),
        before any work. ``kwargs`` as :meth:`add_argument`'s."""
        action = self.add_argument(*names, type=Path, **kwargs)
        self._outs.append((action.option_strings[0] if action.option_strings else action.dest,
                           action.dest, kind))
        return action

    def parse_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                   namespace: argparse.Namespace | None = None) -> argparse.Namespace:
        parsed = super().parse_args(args, namespace)
        for flag, dest, kind in self._outs:
            require_writable(self, flag, getattr(parsed, dest), kind)
        return parsed


def cannot_write(path: Path, kind: str = "file") -> str | None:
    """Why ``path`` cannot be written as ``kind``, ``"file"`` (a file written there) or
    ``"dir"`` (a directory made there where missing, and files written into it), or None where
    it can: what every command that takes ``--out`` asks before any work. Nothing is left
    behind (a temporary file in the nearest existing folder is made and removed at once)."""
    try:
        if kind == "file" and path.is_dir():
            return "it is a directory"
        if kind == "dir" and path.exists() and not path.is_dir():
            return "a file of that name is in the way"
        folder = (path if kind == "dir" else path.parent).absolute()
        while not folder.exists() and folder != folder.parent:
            folder = folder.parent
        if not folder.is_dir():
            return f"{folder} is not a directory"
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as err:
        return str(err.strerror or err)
    return None


def require_writable(parser: argparse.ArgumentParser, flag: str, path: Path | None,
                     kind: str = "file") -> None:
    """Exit as ``parser``'s errors do, in one line naming ``flag path`` and why, unless
    ``path`` can be written as ``kind`` (:func:`cannot_write`) or is None (not asked for):
    the check every command that takes ``--out`` makes right after parsing, before any work."""
    reason = None if path is None else cannot_write(path, kind)
    if reason is not None:
        parser.error(f"{flag} {path}: cannot write there ({reason})")


def _at_least(cast: Callable[[str], float], minimum: float, kind: str) -> Callable[[str], Any]:
    """An argparse type: ``cast(text)``, at least ``minimum``; errors name the bad value."""

    def parse(text: str):
        try:
            value = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not {kind}") from None
        if not value >= minimum:  # also rejects NaN
            raise argparse.ArgumentTypeError(f"{value} must be >= {minimum}")
        return value

    return parse


positive_int = _at_least(int, 1, "an integer")
nonnegative_int = _at_least(int, 0, "an integer")
nonnegative_float = _at_least(float, 0, "a number")


def finite_float(text: str) -> float:
    """An argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"'{text}' must be finite")
    return value


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    value = finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text} must be > 0")
    return value


def one_of(names: Sequence[str]) -> Callable[[str], str]:
    """An argparse type: one of ``names``, for an item of :func:`csv_of` (argparse's
    ``choices`` would check the whole list); the error lists them."""

    def parse(text: str) -> str:
        if text not in names:
            raise argparse.ArgumentTypeError(f"'{text}' is not one of {', '.join(names)}")
        return text

    return parse


def _positive_int_tuple(text: str, too_small: str) -> tuple[int, ...]:
    """Comma-separated integers, each >= 1; ``too_small`` is the error's text after the value."""
    try:
        values = tuple(int(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a comma-separated list of integers") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"'{text}'{too_small}")
    return values


def positive_ints(text: str) -> tuple[int, ...]:
    """An argparse type: comma-separated integers, each >= 1 (trials, steps)."""
    return _positive_int_tuple(text, ": every entry must be >= 1")


def widths(text: str) -> tuple[int, ...]:
    """An argparse type: comma-separated layer widths, each >= 1."""
    return _positive_int_tuple(text, " must list widths >= 1")


def csv_of(check: Callable[[str], Any]) -> Callable[[str], list[str]]:
    """An argparse type: a comma-separated list, each item checked by ``check``. The items stay
    as typed, because they go into the runs' command lines verbatim (what reuse matches on)."""

    def parse(text: str) -> list[str]:
        items = [t for t in text.split(",") if t]
        if not items:
            raise argparse.ArgumentTypeError(f"'{text}' lists nothing")
        for item in items:
            check(item)
        return items

    return parse
