"""``python -m runs.report``: ``docs/results.md``, a plot per task and the README's results
summary, all from the records ``python -m runs.record`` keeps under ``docs/results``.

Every number comes from a record (or the published figures in tests/data), none by hand.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from runs.argtypes import CleanParser
from runs.curate.figures import summary_rows
from runs.curate.markdown import rel
from runs.curate.plot import plot_task
from runs.curate.record import DEFAULT_DEST, RecordError
from runs.curate.records import load_published, load_records
from runs.curate.render import MARKERS, readme_summary, render_report, replace_between_markers
from runs.rundir import PUBLISHED


@dataclass(frozen=True)
class Written:
    """What ``write_report`` wrote."""

    report: Path
    plots: dict[str, Path]
    readme_updated: bool


def write_report(records_root: Path = DEFAULT_DEST, out: Path = Path("docs") / "results.md",
                 readme: Path | None = Path("README.md"),
                 published_path: Path = PUBLISHED) -> Written:
    """Write the report, one plot per task (``records_root/<task>.png``) and, where the README
    has the markers, its summary; ``RecordError`` if there is no record to report."""
    records = load_records(records_root)
    if not records:
        raise RecordError(f"{records_root}: no records (make them with python -m runs.record)")
    published = load_published(published_path)
    tasks = sorted({r.task for r in records})
    plots = {t: plot_task(t, [r for r in records if r.task == t], published.get(t),
                          records_root / f"{t}.png") for t in tasks}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render_report(records, published, plots, out))
    updated = False
    if readme is not None and readme.is_file():
        block = readme_summary(summary_rows(records, published), rel(out, readme.parent))
        text = readme.read_text()
        new = replace_between_markers(text, block)
        if new is not None:
            if new != text:
                readme.write_text(new)
            updated = True
    return Written(out, plots, updated)


def main(argv: Sequence[str] | None = None) -> None:
    p = CleanParser(prog="python -m runs.report", description=__doc__.split("\n\n")[0])
    p.add_argument("--records", type=Path, default=DEFAULT_DEST,
                   help="the records, one folder per task (default: %(default)s)")
    p.add_argument("--out", type=Path, default=Path("docs") / "results.md",
                   help="the report (default: %(default)s)")
    p.add_argument("--readme", type=Path, default=Path("README.md"),
                   help="file whose results-summary markers get the summary (default: %(default)s)")
    p.add_argument("--published", type=Path, default=PUBLISHED,
                   help="published figures by task (default: tests/data/published_pets.json)")
    args = p.parse_args(argv)
    try:
        written = write_report(args.records, args.out, args.readme, args.published)
    except (RecordError, OSError, json.JSONDecodeError) as err:
        p.error(str(err).splitlines()[0])
    print(f"report: {written.report}; plots: {', '.join(str(v) for v in written.plots.values())}")
    if written.readme_updated:
        print(f"{args.readme}: results summary updated")
    elif not args.readme.is_file():
        print(f"{args.readme}: not found; no summary written")
    else:
        print(f"{args.readme}: no {MARKERS[0]} ... {MARKERS[1]} markers; left untouched")

