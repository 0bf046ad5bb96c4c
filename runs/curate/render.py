"""The markdown of ``docs/results.md`` and of the README's results summary."""
from __future__ import annotations

import statistics
from collections.abc import Sequence
from pathlib import Path

from runs.curate.figures import (
    AT_TRIALS,
    GroupSummary,
    projection,
    run_summary,
    short_of,
    summary_rows,
)
from runs.curate.headline import HEADLINE_TRIALS, Selection
from runs.curate.headline_md import (
    aggregate_lines,
    cost_table,
    differences_table,
    headline_table,
    method_note,
)
from runs.curate.markdown import DASH, num, rel, span, table
from runs.curate.records import Machine, Published, Record, RunMeta
from runs.curate.scores import Headline
from runs.curate.verdict import hybrid_section
from runs.drive.summary import region_pct
from runs.rundir.names import TRIALS
from runs.rundir.trials import read_trials

MARKERS = ("<!-- results-summary:start -->", "<!-- results-summary:end -->")
"""The README lines between which the results summary goes."""

_INTRO = (
    "Written by `python -m runs.report` from the records made by `python -m runs.record "
    "RUN_DIR` (config.json, trials.csv, learning_curve.png and run.json per run); do not "
    "edit by hand. Returns are of MPC trials (trial 0, random actions, is left out). "
    "Published figures are read off the PETS paper's plots "
    "(`runs/data/published_pets.json`); the check compares the mean over seeds of the "
    "best return within the published trials with the published return minus its "
    "tolerance. Wall times are as the runs saw them, including whatever else shared "
    "the machine, which run.json does not record (docs/benchmarks.md has idle-machine "
    "costs). The headline pools, per task and model, only records of runs at today's "
    "preset that ran the headline's trials, one per seed; every other record is in the "
    "archive below with the reason, and a run whose planner differs from today's preset "
    "of its name says how in its model column (e.g. `population 200`). What was found "
    "out about the runs: docs/reproduction.md.")


def render_report(records: Sequence[Record], published: dict[str, Published],
                  plots: dict[str, Path], out: Path, selection: Selection | None = None,
                  headline: Headline | None = None) -> str:
    """The markdown of ``docs/results.md``: the headline (``headline`` over ``selection``'s
    rows), each task's headline records, then the archive of every other record; ``plots``
    maps tasks to their plot files."""
    lines = ["# Results", "", _INTRO]
    if selection is not None and headline is not None:
        lines += ["", "## Headline: today's defaults", "", method_note(headline), ""]
        lines += headline_table(headline)
        lines += ["", "Paired differences (same seeds):", ""] + differences_table(headline)
        lines += ["", *aggregate_lines(headline)]
        lines += ["", "Cost per trial, means over the headline records' MPC trials as they ran "
                  "(other work may have shared the machine):", ""] + cost_table(headline)
        for task in sorted({t for t, _ in selection.rows}):
            runs = [r for (t, _), rs in selection.rows.items() if t == task for r in rs]
            lines += _task_section(task, runs, published.get(task), plots.get(task), out,
                                   heading=f"{task} (headline: {HEADLINE_TRIALS[task]} trials)")
        archived = [r for r, _ in selection.archive]
    else:
        archived = list(records)
    lines += ["", "## Archive", "",
              "Every record outside the headline, kept for its history; none is pooled into "
              "a headline row.", ""]
    if selection is not None:
        lines += table(("record", "why it is not in the headline"),
                       [(r.name, why) for r, why in selection.archive])
        lines += ["", "### Archive: records grouped by configuration", ""]
    lines += _summary_table(summary_rows(archived, published))
    by_task: dict[str, list[Record]] = {}
    for r in archived:
        by_task.setdefault(r.task, []).append(r)
    for task, runs in by_task.items():
        plot = None if selection is not None and task in HEADLINE_TRIALS else plots.get(task)
        lines += _task_section(task, runs, published.get(task), plot, out,
                               heading=f"Archive: {task}", level="###")
    hybrid = hybrid_section(archived, published)
    if hybrid:
        lines += ["", "### Archive: the hybrid against the ensemble, by experiment"] + [
            x.replace("### ", "#### ") for x in hybrid]
    return "\n".join(lines) + "\n"


def readme_summary(h: Headline, plots: dict[str, Path], link: str, root: Path) -> str:
    """What goes between the README's markers: the headline table, the across-task line and
    one figure per headline task (``plots`` by task, linked relative to ``root``)."""
    lines = headline_table(h)
    if h.improvement is not None:
        tasks = next(iter(h.aggregates.values())).tasks
        lines += ["", f"Across {', '.join(tasks)} (published-normalised best return): "
                  + "; ".join(f"{m} mean {a.mean.text('.3f')}, IQM {a.iqm.text('.3f')}"
                              for m, a in h.aggregates.items())
                  + f"; P(epinet > ensemble) {h.improvement.text('.2f')}."]
    figures = [f"![{t}: best return so far, today's defaults]({rel(p, root)})"
               for t, p in sorted(plots.items()) if t in {r.task for r in h.rows}]
    lines += ["", *figures] if figures else []
    return "\n".join(lines + ["", f"Intervals, paired differences, costs and every record: "
                                   f"[{link}]({link})."])


def replace_between_markers(text: str, block: str,
                            markers: tuple[str, str] = MARKERS) -> str | None:
    """``text`` with what lies between ``markers`` (the results summary's) replaced by
    ``block``; None when the markers are missing or out of order."""
    start, end = text.find(markers[0]), text.find(markers[1])
    if start < 0 or end < start:
        return None
    head = text[: start + len(markers[0])]
    return f"{head}\n{block}\n{text[end:]}"


# The report's parts ---------------------------------------------------------------------------

def _summary_table(groups: Sequence[GroupSummary]) -> list[str]:
    return table(
        ("task", "model", "preset", "seeds", "trials", "best return mean (min–max)",
         "published", "check (mean vs published − tolerance)"),
        [(g.task, g.model, g.preset, f"{len(g.seeds)} ({', '.join(map(str, g.seeds))})",
          span(g.trials, "d"), _best_cell(g), _published_cell(g.published), _check_cell(g))
         for g in groups])


def _task_section(task: str, runs: Sequence[Record], fig: Published | None, plot: Path | None,
                  out: Path, heading: str | None = None, level: str = "##") -> list[str]:
    """One task's heading, published figure, plot, runs, projections and provenance."""
    lines = ["", f"{level} {heading or task}", ""]
    if fig is not None:
        lines += [f"Published: {fig.ret:g} within {fig.trials} trials, tolerance "
                  f"{fig.tolerance:g} ({fig.source}).", ""]
    if plot is not None:
        lines += [f"![{task}: best return so far per trial]({rel(plot, out.parent)})", ""]
    lines += _runs_table(runs, fig, out)
    lines += _region_table(runs)
    if fig is not None:
        lines += _projection_table(runs, fig)
    lines += ["", "Provenance:", ""]
    lines += _provenance_table(runs)
    return lines


def _runs_table(runs: Sequence[Record], fig: Published | None, out: Path) -> list[str]:
    pub_ret = DASH if fig is None else f"{fig.ret:g}"
    pub_trials = DASH if fig is None else str(fig.trials)
    rows = []
    for r in runs:
        s = run_summary(r)
        best = DASH if s.best is None else f"{s.best:.1f} (trial {s.best_trial})"
        rows.append((f"[{r.name}]({rel(r.path, out.parent)}/)", r.label, r.preset,
                     str(r.seed), best, pub_ret, *(num(s.at[n]) for n in AT_TRIALS),
                     str(s.trials), pub_trials, _duration(s.wall_s)))
    return table(("run", "model", "preset", "seed", "best return (trial)", "published",
                  *(f"return at trial {n}" for n in AT_TRIALS), "trials run",
                  "published trials", "wall time"), rows)


def _region_table(runs: Sequence[Record]) -> list[str]:
    """Per model, the percent of MPC steps spent in the task's marked region (the noisy TV's
    band; ``region_share`` of trials.csv) over all trials and in the last; nothing where no
    record has it."""
    by_label: dict[str, list[tuple[int, float, float]]] = {}
    for r in runs:
        rows = read_trials(r.path / TRIALS)
        share = region_pct(rows)
        if share is None or len(rows) < 2:
            continue
        by_label.setdefault(r.label, []).append(
            (r.seed, share, region_pct(rows[-2:]) or 0.0))
    if not by_label:
        return []
    lines = ["", "Steps in the task's marked region (percent of MPC steps; `region_share` "
             "in trials.csv):", ""]
    rows_out = [(label, f"{len(v)} ({', '.join(str(s) for s, _, _ in v)})",
                 _mean_span([a for _, a, _ in v]), _mean_span([b for _, _, b in v]))
                for label, v in by_label.items()]
    return lines + table(("model", "seeds", "all MPC trials, mean (min–max)",
                          "last trial, mean (min–max)"), rows_out)


def _mean_span(values: Sequence[float]) -> str:
    if len(values) == 1:
        return f"{values[0]:.1f}"
    return f"{statistics.mean(values):.1f} ({min(values):.1f}{DASH}{max(values):.1f})"


def _projection_table(runs: Sequence[Record], fig: Published) -> list[str]:
    """Where the runs short of both the published trials and the target point; nothing when
    none is."""
    heading = [(r, p) for r in runs if short_of(run_summary(r).best, fig.target)
               if (p := projection(r, fig.trials)) is not None]
    if not heading:
        return []
    lines = ["", f"Where the runs short of both {fig.trials} trials and the target "
             f"({fig.target:g}) point: a straight line through the last half of each "
             "one's best-so-far curve against ln(trial), carried to trial "
             f"{fig.trials}. Learning curves bend and level off, so read it as a "
             "direction, not a forecast.", ""]
    rows = [(r.name, str(r.meta.trials), num(run_summary(r).best), str(p.from_trial),
             f"{p.per_doubling:+.1f}", f"{p.projected:.1f}", f"{fig.ret:g}")
            for r, p in heading]
    return lines + table(("run", "trials run", "best so far", "line fitted from trial",
                          "gain per doubling of trials", f"line at trial {fig.trials}",
                          "published"), rows)


def _provenance_table(runs: Sequence[Record]) -> list[str]:
    return table(("run", "commit", "recorded (UTC)", "last trial (UTC)", "machine",
                  "torch threads", "notes"),
                 [(r.name, _commit_cell(r.meta), r.meta.date, r.meta.last_trial_at,
                   _machine_cell(r.meta.machine), _threads_cell(r.meta), _notes_cell(r))
                  for r in runs])


# Cells ----------------------------------------------------------------------------------------

def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds:.0f} s ({seconds / 60:.1f} min)"
    return f"{seconds:.0f} s ({seconds / 3600:.1f} h)"


def _best_cell(g: GroupSummary) -> str:
    if not g.best:
        return DASH
    if len(g.best) == 1:
        return num(g.best[0])
    return f"{g.best_mean:.1f} ({min(g.best):.1f}{DASH}{max(g.best):.1f})"


def _published_cell(fig: Published | None) -> str:
    return DASH if fig is None else f"{fig.ret:g} in {fig.trials} trials"


def _check_cell(g: GroupSummary) -> str:
    fig = g.published
    if fig is not None and g.other_length:
        return f"not comparable ({g.other_length}-step episodes)"
    if fig is None or g.reached is None:
        return DASH
    mean = statistics.mean(g.best_within_published)
    verdict = "reached" if g.reached else "not reached"
    if not g.reached and max(g.trials) < fig.trials:
        verdict += f" yet ({max(g.trials)} of {fig.trials} trials)"
    return f"{mean:.1f} vs {fig.target:g}: {verdict}"


def _machine_cell(m: Machine) -> str:
    return f"{m.cpu or 'unknown CPU'}, {m.cores} cores, {m.gpu or 'no GPU'}"


def _commit_cell(meta: RunMeta) -> str:
    if meta.commit is None:
        return "not a git checkout"
    return f"`{meta.commit[:10]}`" + (" (dirty)" if meta.dirty else "")


def _threads_cell(meta: RunMeta) -> str:
    if meta.torch_threads is not None:
        return str(meta.torch_threads)
    return meta.torch_threads_note


def _notes_cell(r: Record) -> str:
    notes = []
    if r.meta.resumed:
        notes.append("cut off and resumed (wall time excludes the pause)")
    if r.meta.resumed_with:
        notes.append("continued by code at " + ", ".join(f"`{c[:10]}`" for c in r.meta.resumed_with))
    if r.meta.planning_dtype_changes:
        notes.append("planned in " + ", then ".join(r.meta.planning_dtype_changes))
    if r.meta.cpu_changes:
        notes.append("continued on " + ", then ".join(r.meta.cpu_changes))
    if r.meta.restarted:
        notes.append("cut off and restarted from trial 0")
    if r.trials_planned is not None and r.meta.trials < r.trials_planned:
        notes.append(f"{r.meta.trials} of {r.trials_planned} planned trials when recorded")
    return "; ".join(notes) or DASH
