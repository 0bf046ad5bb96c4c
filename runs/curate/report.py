"""``python -m runs.report``: ``docs/results.md``, a plot per task and the README's results
summary, all from the records ``python -m runs.record`` keeps under ``docs/results``.

Every number comes from a record (or the published figures in runs/data), none by hand.
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from runs.argtypes import CleanParser
from runs.curate.headline import HEADLINE_TRIALS, select
from runs.curate.headline_md import (
    HEADLINE_JSON,
    aggregate_lines,
    cost_table,
    differences_table,
    headline_changes,
    headline_record,
    headline_table,
    method_note,
)
from runs.curate.markdown import rel
from runs.curate.plot import plot_headline, plot_task
from runs.curate.record import DEFAULT_DEST, RecordError
from runs.curate.records import load_published, load_records
from runs.curate.render import MARKERS, readme_summary, render_report, replace_between_markers
from runs.curate.scores import headline
from runs.rundir.published import PUBLISHED

VERDICT_MARKERS = ("<!-- verdict:start -->", "<!-- verdict:end -->")
"""The lines of the verdict page (docs/hybrid.md) between which the headline's tables go."""


@dataclass(frozen=True)
class Written:
    """What ``write_report`` wrote."""

    report: Path
    plots: dict[str, Path]
    readme_updated: bool
    changes: tuple[str, ...] = ()
    """What the report changed in the headline (:func:`headline_changes`)."""
    verdict_updated: bool = False


def write_report(records_root: Path = DEFAULT_DEST, out: Path = Path("docs") / "results.md",
                 readme: Path | None = Path("README.md"),
                 published_path: Path = PUBLISHED, verdict_page: Path | None = None) -> Written:
    """Write the report, one plot per task (``records_root/<task>.png``: the headline's two
    models where the task has a headline, else every record), ``records_root/headline.json``
    and, where the README and ``verdict_page`` have their markers, the headline there;
    ``RecordError`` if there is no record to report."""
    records = load_records(records_root)
    if not records:
        raise RecordError(f"{records_root}: no records (make them with python -m runs.record)")
    published = load_published(published_path)
    selection = select(records)
    top = headline(selection, published)
    tasks = sorted({r.task for r in records})
    plots = {}
    for t in tasks:
        path = records_root / f"{t}.png"
        if t in HEADLINE_TRIALS:
            rows = {m: rs for (task, m), rs in selection.rows.items() if task == t}
            plots[t] = plot_headline(t, rows, HEADLINE_TRIALS[t], published.get(t), path)
        else:
            plots[t] = plot_task(t, [r for r in records if r.task == t], published.get(t), path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render_report(records, published, plots, out, selection, top))
    kept = records_root / HEADLINE_JSON
    old = json.loads(kept.read_text()) if kept.is_file() else None
    new = headline_record(top)
    kept.write_text(json.dumps(new, indent=1) + "\n")
    updated = False
    if readme is not None and readme.is_file():
        block = readme_summary(top, plots, rel(out, readme.parent), readme.parent)
        updated = _fill(readme, MARKERS, block)
    verdict_updated = False
    if verdict_page is not None and verdict_page.is_file():
        block = "\n".join([method_note(), "", *headline_table(top), "",
                           "Paired differences, epinet minus ensemble (same seeds):", "",
                           *differences_table(top), "", *aggregate_lines(top), "",
                           "Cost per trial on the same CPU (means over the headline records' "
                           "MPC trials, as they ran):", "", *cost_table(top)])
        verdict_updated = _fill(verdict_page, VERDICT_MARKERS, block)
    return Written(out, plots, updated, tuple(headline_changes(old, new)), verdict_updated)


def _fill(path: Path, markers: tuple[str, str], block: str) -> bool:
    """Put ``block`` between ``markers`` in ``path``; False where it lacks them."""
    text = path.read_text()
    new = replace_between_markers(text, block, markers)
    if new is None:
        return False
    if new != text:
        path.write_text(new)
    return True


def main(argv: Sequence[str] | None = None) -> None:
    p = CleanParser(prog="python -m runs.report", description=__doc__.split("\n\n")[0])
    p.add_argument("--records", type=Path, default=DEFAULT_DEST,
                   help="the records, one folder per task (default: %(default)s)")
    p.add_argument("--out", type=Path, default=Path("docs") / "results.md",
                   help="the report (default: %(default)s)")
    p.add_argument("--readme", type=Path, default=Path("README.md"),
                   help="file whose results-summary markers get the summary (default: %(default)s)")
    p.add_argument("--published", type=Path, default=PUBLISHED,
                   help="published figures by task (default: runs/data/published_pets.json)")
    p.add_argument("--verdict", type=Path, default=Path("docs") / "hybrid.md",
                   help=f"file whose {VERDICT_MARKERS[0]} markers get the headline's tables "
                        "(default: %(default)s)")
    args = p.parse_args(argv)
    try:
        written = write_report(args.records, args.out, args.readme, args.published, args.verdict)
    except (RecordError, OSError, json.JSONDecodeError) as err:
        p.error(str(err).splitlines()[0])
    print(f"report: {written.report}; plots: {', '.join(str(v) for v in written.plots.values())}")
    for line in written.changes:
        print(line)
    if written.verdict_updated:
        print(f"{args.verdict}: verdict tables updated")
    if written.readme_updated:
        print(f"{args.readme}: results summary updated")
    elif not args.readme.is_file():
        print(f"{args.readme}: not found; no summary written")
    else:
        print(f"{args.readme}: no {MARKERS[0]} ... {MARKERS[1]} markers; left untouched")

