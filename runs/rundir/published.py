"""The published PETS figures (``runs/data/published_pets.json``, package data): the returns
read off the paper's plots that the reproductions, the report and the comparison's targets are
held against. The file is their one source: nothing else spells a figure."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

PUBLISHED = Path(__file__).resolve().parents[1] / "data" / "published_pets.json"
"""The published PETS figures the reproductions and the report are held against."""


def read_published(path: Path = PUBLISHED) -> dict[str, Any]:
    """The JSON in ``path``: per task a figure (``return``, ``trials``, ``tolerance``,
    ``source``), and notes under keys starting with ``_``. The file is the project's own, not
    data from anyone: a missing or malformed one raises ``OSError`` or
    ``json.JSONDecodeError``."""
    return json.loads(path.read_text())


def published_figures(path: Path = PUBLISHED) -> dict[str, dict[str, Any]]:
    """The figures of :func:`read_published` by task, without its notes."""
    return {k: v for k, v in read_published(path).items() if not k.startswith("_")}
