"""The one way the commands finish a matplotlib figure of one axes and save it: labelled axes,
a light grid, the legend, PNG at 100 dpi, written as every run-directory file is
(:func:`runs.rundir.atomic.write_file`: a kill leaves the old picture or the new one)."""
from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from runs.rundir.atomic import write_file


def save_figure(fig: Any, ax: Any, path: Path, xlabel: str, ylabel: str, title: str,
                title_size: float | None = None, legend_size: float | None = None) -> Path:
    """Label ``ax`` (``title_size`` and ``legend_size`` in points; None: matplotlib's), lay
    ``fig`` out, write it to ``path`` as PNG and close it; returns ``path``."""
    import matplotlib.pyplot as plt

    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=title_size)
    ax.legend(fontsize=legend_size)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=100)
    plt.close(fig)
    write_file(path, png.getvalue())
    return path
