"""The size of a package of Python, in lines of the files and in lines of code.

``python -m tools.code_size runs/launch runs/drive`` prints, per folder and in all, the lines
of its ``.py`` files (what ``cat ... | wc -l`` counts) and the lines that hold code: neither
blank, nor a comment alone, nor inside a docstring. The second is the size of what a reader
has to follow; the first counts the field docstrings too, which are the flags' help
(``runs.launch.flags.LauncherFlags``).
"""
from __future__ import annotations

import argparse
import ast
import io
import tokenize
from collections.abc import Sequence
from pathlib import Path

_SKIPPED = {tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
            tokenize.ENCODING, tokenize.ENDMARKER}


def code_lines(source: str) -> int:
    """Lines of ``source`` that hold a token of code: docstrings (a string alone as a
    statement), comments and blank lines left out."""
    docs: set[int] = set()
    for node in ast.walk(ast.parse(source)):
        if (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)):
            docs.update(range(node.lineno, (node.end_lineno or node.lineno) + 1))
    lines: set[int] = set()
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type not in _SKIPPED:
            lines.update(n for n in range(token.start[0], token.end[0] + 1) if n not in docs)
    return len(lines)


def sizes(folder: Path) -> tuple[int, int]:
    """``(lines, code lines)`` of the ``.py`` files below ``folder``."""
    texts = [p.read_text() for p in sorted(folder.rglob("*.py"))]
    return sum(t.count("\n") for t in texts), sum(code_lines(t) for t in texts)


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m tools.code_size", description=__doc__.split("\n\n")[0])
    p.add_argument("folders", type=Path, nargs="+", metavar="FOLDER")
    args = p.parse_args(argv)
    total = [0, 0]
    for folder in args.folders:
        if not folder.is_dir():
            p.error(f"{folder}: not a folder")
        lines, code = sizes(folder)
        total = [total[0] + lines, total[1] + code]
        print(f"{folder}: {lines} lines, {code} of code")
    if len(args.folders) > 1:
        print(f"in all: {total[0]} lines, {total[1]} of code")


if __name__ == "__main__":
    main()
