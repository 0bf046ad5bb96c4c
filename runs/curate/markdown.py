"""The markdown pieces the report and the model comparison share: tables, number cells and
links relative to the report."""
from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

DASH = "–"
"""What a cell holds where there is no figure."""


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """The lines of a markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def num(value: float | None) -> str:
    """A return or a time to one decimal; :data:`DASH` for none."""
    return DASH if value is None else f"{value:.1f}"


def small(value: float | None) -> str:
    """A loss or a spread to three significant figures; :data:`DASH` for none."""
    return DASH if value is None else f"{value:.3g}"


def span(values: Sequence[float], fmt: str = ".1f") -> str:
    """``a`` or ``a–b``."""
    if not values:
        return DASH
    lo, hi = min(values), max(values)
    return f"{lo:{fmt}}" if lo == hi else f"{lo:{fmt}}{DASH}{hi:{fmt}}"


def rel(path: Path, start: Path) -> str:
    """``path`` relative to ``start``, with forward slashes: a link that works in the repo."""
    return Path(os.path.relpath(path.resolve(), start.resolve())).as_posix()
