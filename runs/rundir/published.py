"""The published PETS figures (``runs/data/published_pets.json``, package data): the returns
read off the paper's plots that the reproductions and the report are held against."""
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
