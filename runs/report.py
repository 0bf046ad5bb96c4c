"""``python -m runs.report``: ``docs/results.md``, a plot per task and the README's results
summary, all from the records ``python -m runs.record`` keeps under ``docs/results``.

A report of other records (``--records DIR``) or into another file (``--out FILE``) writes only
that file and, beside it, its plots and ``headline.json``: the README and docs/hybrid.md are
written from them only when asked (``--update-front-page``, ``--readme``, ``--verdict``).

Every number comes from a record (or the published figures in runs/data), none by hand.
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from runs.argtypes import CleanParser, require_writable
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
from runs.curate.records import DEFAULT_DEST, RecordError, load_published, load_records
from runs.curate.render import MARKERS, readme_summary, render_report, replace_between_markers
from runs.curate.scores import headline
from runs.rundir.published import PUBLISHED

VERDICT_MARKERS = ("<!-- verdict:start -->", "<!-- verdict:end -->")
"""The lines of the verdict page (docs/hybrid.md) between which the headline's tables go."""
DEFAULT_OUT = Path("docs") / "results.md"
"""The repository's report."""
FRONT_PAGE = Path("README.md")
"""The README, whose results summary the repository's report fills."""
VERDICT_PAGE = Path("docs") / "hybrid.md"
"""The verdict page, whose tables the repository's report fills."""


@dataclass(frozen=True)
class Written:
    """What ``write_report`` wrote."""

    report: Path
    plots: dict[str, Path]
    readme_updated: bool
    changes: tuple[str, ...] = ()
    """What the report changed in the headline (:func:`headline_changes`)."""
    verdict_updated: bool = False


def write_report(records_root: Path = DEFAULT_DEST, out: Path = DEFAULT_OUT,
                 readme: Path | None = Path("README.md"),
                 published_path: Path = PUBLISHED, verdict_page: Path | None = None,
                 figures: Path | None = None) -> Written:
    """Write the report, one plot per task (``figures/<task>.png``: the headline's two
    models where the task has a headline, else every record), ``figures/headline.json``
    and, where the README and ``verdict_page`` have their markers, the headline there;
    ``figures`` defaults to ``records_root``. ``RecordError`` if there is no record to
    report."""
    figures = records_root if figures is None else figures
    records = load_records(records_root)
    if not records:
        raise RecordError(f"{records_root}: no records (make them with python -m runs.record)")
    published = load_published(published_path)
    selection = select(records)
    top = headline(selection, published)
    tasks = sorted({r.task for r in records})
    out.parent.mkdir(parents=True, exist_ok=True)
    figures.mkdir(parents=True, exist_ok=True)
    plots = {}
    for t in tasks:
        path = figures / f"{t}.png"
        if t in HEADLINE_TRIALS:
            rows = {m: rs for (task, m), rs in selection.rows.items() if task == t}
            plots[t] = plot_headline(t, rows, HEADLINE_TRIALS[t], published.get(t), path)
        else:
            plots[t] = plot_task(t, [r for r in records if r.task == t], published.get(t), path)
    out.write_text(render_report(records, published, plots, out, selection, top))
    kept = figures / HEADLINE_JSON
    old = json.loads(kept.read_text()) if kept.is_file() else None
    new = headline_record(top)
    kept.write_text(json.dumps(new, indent=1) + "\n")
    updated = False
    if readme is not None and readme.is_file():
        block = readme_summary(top, plots, rel(out, readme.parent), readme.parent)
        updated = _fill(readme, MARKERS, block)
    verdict_updated = False
    if verdict_page is not None and verdict_page.is_file():
        block = "\n".join([method_note(top), "", *headline_table(top), "",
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
    p.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help="the report; with other records or another report than the "
                   "repository's, the plots and headline.json go beside it (default: %(default)s)")
    p.add_argument("--readme", type=Path, default=None,
                   help="file whose results-summary markers get the summary (default: "
                   f"{FRONT_PAGE} for the repository's own records and report, or with "
                   "--update-front-page; else none)")
    p.add_argument("--published", type=Path, default=PUBLISHED,
                   help="published figures by task (default: runs/data/published_pets.json)")
    p.add_argument("--verdict", type=Path, default=None,
                   help=f"file whose {VERDICT_MARKERS[0]} markers get the headline's tables "
                        f"(default: {VERDICT_PAGE} when the README is written by default; else "
                        "none)")
    p.add_argument("--update-front-page", action="store_true",
                   help=f"write {FRONT_PAGE}'s summary and {VERDICT_PAGE}'s tables from records "
                   f"other than {DEFAULT_DEST} or into another report too (default: only "
                   "from the repository's own)")
    args = p.parse_args(argv)
    # the repository's own report writes its front page; a report of other records, or into
    # another file, writes only beside --out unless told otherwise
    home = _same(args.records, DEFAULT_DEST) and _same(args.out, DEFAULT_OUT)
    front = home or args.update_front_page
    readme = args.readme if args.readme is not None else FRONT_PAGE if front else None
    verdict = args.verdict if args.verdict is not None else VERDICT_PAGE if front else None
    figures = args.records if home else args.out.parent
    require_writable(p, "--out", args.out)
    require_writable(p, "--records" if home else "--out", figures, "dir")
    for flag, page in (("--readme", readme), ("--verdict", verdict)):
        if page is not None and page.is_file():
            require_writable(p, flag, page)
    try:
        written = write_report(args.records, args.out, readme, args.published, verdict,
                               figures=figures)
    except (RecordError, OSError, json.JSONDecodeError) as err:
        p.error(str(err).splitlines()[0])
    print(f"report: {written.report}; plots: {', '.join(str(v) for v in written.plots.values())}")
    for line in written.changes:
        print(line)
    if written.verdict_updated:
        print(f"{verdict}: verdict tables updated")
    untouched = [str(page) for page, chosen in ((FRONT_PAGE, readme), (VERDICT_PAGE, verdict))
                 if chosen is None]
    if untouched:
        print(f"{', '.join(untouched)}: left untouched (the records or the report are not the "
              "repository's own; --update-front-page writes them)")
    if readme is not None:
        print(f"{readme}: results summary updated" if written.readme_updated
              else f"{readme}: not found; no summary written" if not readme.is_file()
              else f"{readme}: no {MARKERS[0]} ... {MARKERS[1]} markers; left untouched")


def _same(path: Path, default: Path) -> bool:
    """Whether ``path`` is ``default`` (relative to the working directory, as the defaults
    are)."""
    return path.resolve() == default.resolve()


if __name__ == "__main__":
    main()
