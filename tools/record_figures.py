"""What the figure tools drawn from records share: their command line (a folder of records,
``--out``, ``--match``, ``--title``) and how a figure is finished and saved."""
from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from runs.argtypes import CleanParser, require_writable


def parse(prog: str, description: str | None, folder_help: str,
          argv: Sequence[str] | None) -> tuple[argparse.ArgumentParser, list[Path], Path, str]:
    """The parser, the records (the folder's entries with a ``trials.csv`` whose name holds
    ``--match``; none is a usage error), the PNG to write and the title."""
    p = CleanParser(prog=prog, description=description)
    p.add_argument("records", type=Path, help=folder_help)
    p.add_argument("--out", type=Path, required=True, help="the PNG to write")
    p.add_argument("--match", default="", help="only records whose name holds this text")
    p.add_argument("--title", default="", help="the figure's title (say date, commit, CPU)")
    args = p.parse_args(argv)
    require_writable(p, "--out", args.out)
    records = sorted(d for d in args.records.iterdir()
                     if (d / "trials.csv").is_file() and args.match in d.name)
    if not records:
        p.error(f"{args.records}: no record whose name holds '{args.match}'")
    return p, records, args.out, args.title


def finish(fig: Any, legend_axes: Any, out: Path, title: str) -> Path:
    """``fig`` with its legend outside ``legend_axes`` and ``title`` above, saved to ``out``."""
    import matplotlib.pyplot as plt

    legend_axes.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out
