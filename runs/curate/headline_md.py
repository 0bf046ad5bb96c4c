"""The headline's markdown (the README's table, the verdict page's tables) and its record in
``docs/results/headline.json``, by which ``runs.report`` says what a new report changed."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from runs.curate.markdown import DASH, table
from runs.curate.scores import BASELINE, HYBRID, LAST, LEVEL_SHARE, Headline, Row
from runs.curate.stats import (
    AGGREGATE_METHOD,
    CONFIDENCE,
    MAX_SEEDS,
    MIN_AGGREGATE_RUNS,
    PER_TASK_METHOD,
    REPS,
    Estimate,
)

HEADLINE_JSON = "headline.json"
"""The file under the records' folder that holds the last report's headline numbers."""


def _est(e: Estimate | None, fmt: str = ".1f") -> str:
    return DASH if e is None else e.text(fmt)


def _signed(e: Estimate | None) -> str:
    return DASH if e is None else e.text("+.1f")


def _seeds(row: Row) -> str:
    return DASH if not row.records else f"{len(row.records)} ({', '.join(map(str, row.seeds))})"


def _needs(n: int | None, margin: float) -> str:
    """What an undecided verdict lacks: ``±18.0 needs about 7 seeds``."""
    if n is None:
        return f"±{margin:.1f}: the mean sits on the margin, no seed count decides"
    if n > MAX_SEEDS:
        return f"±{margin:.1f} needs more than {MAX_SEEDS} seeds"
    return f"±{margin:.1f} needs about {n} seeds"


def _verdict_cell(row: Row) -> str:
    if row.diff is None:
        return row.word
    prep = {"ahead": "of", "level": "with", "behind": ""}.get(row.word.split(" ")[0], "against")
    cell = f"{row.word} {prep} {row.against}".replace("  ", " ") + f" ({_signed(row.diff)})"
    if row.word.startswith("inconclusive") and row.diff.n >= 2:
        cell += f"; {_needs(row.seeds_needed, row.margin)}"
    return cell


def headline_table(h: Headline) -> list[str]:
    """Task x model at today's defaults: both statistics with intervals, seeds, trials, the
    published figure and the verdict word with the difference it rests on."""
    return table(
        ("task", "model", f"best return (mean [{100 * CONFIDENCE:g}% {PER_TASK_METHOD}])",
         f"last {LAST} trials' mean return",
         "seeds", "trials", "published", "verdict (difference)"),
        [(r.task, r.model, _est(r.best), _est(r.last), _seeds(r), str(r.trials),
          DASH if r.published is None else f"{r.published.ret:g} in {r.published.trials} trials",
          _verdict_cell(r)) for r in h.rows])


def differences_table(h: Headline) -> list[str]:
    """Per task, the paired difference epinet minus ensemble over the seeds both ran, with
    its Student-t interval, and what an undecided one would need."""
    def cell(e: Estimate, margin: float, needed: int | None) -> str:
        from runs.curate.scores import verdict

        word = verdict(e, margin)
        text = f"{_signed(e)}, {word}"
        return text + (f" ({_needs(needed, margin)})"
                       if word.startswith("inconclusive") and e.n >= 2 else "")

    return table(("task", "seeds", f"best return, {HYBRID} − {BASELINE}",
                  f"last {LAST} trials' mean, {HYBRID} − {BASELINE}"),
                 [(d.task, ", ".join(map(str, d.seeds)), cell(d.best, d.margin_best, d.seeds_best),
                   cell(d.last, d.margin_last, d.seeds_last))
                  for d in h.differences])


def aggregate_lines(h: Headline) -> list[str]:
    """The across-task aggregates and the probability of improvement, or why there are none."""
    if not h.aggregates:
        return [f"No task has {MIN_AGGREGATE_RUNS} seeds of both models yet: no aggregate "
                "across tasks."]
    tasks = next(iter(h.aggregates.values())).tasks
    rows = [(m, a.mean.text(".3f"), a.iqm.text(".3f"), str(a.mean.n))
            for m, a in h.aggregates.items()]
    lines = [f"Across the tasks with {MIN_AGGREGATE_RUNS} or more seeds of both models "
             f"({', '.join(tasks)}): the best return normalised as (score − random) / "
             "(published − random), with 'random' each task's mean trial-0 (random actions) "
             f"return ({', '.join(f'{t} {h.random[t]:.1f}' for t in tasks)}). Intervals: "
             f"{100 * CONFIDENCE:g}% {AGGREGATE_METHOD} (rliable, {REPS:,} replications, runs "
             "resampled within each task) over the runs counted.", ""]
    lines += table(("model", "mean normalised score", "IQM", "runs"), rows)
    if h.improvement is not None:
        lines += ["", f"Probability that the {HYBRID} beats the {BASELINE} (a run's normalised "
                  f"best return against a run's, averaged over those tasks): "
                  f"{h.improvement.text('.2f')}."]
    return lines


def _precisions(h: Headline | None) -> str:
    """`` (± 5 on cartpole, ...)``: the reading precision of each task's published figure."""
    figs = {} if h is None else {r.task: r.published for r in h.rows if r.published is not None}
    if not figs:
        return ""
    return " (" + ", ".join(f"± {f.precision:g} on {t}" for t, f in sorted(figs.items())) + ")"


def method_note(h: Headline | None = None) -> str:
    """How the headline's numbers are made, in one paragraph."""
    return (f"Intervals: per task, {100 * CONFIDENCE:g}% {PER_TASK_METHOD} confidence intervals "
            "of the mean over seeds (mean ± t(n − 1) · sd / √n), shown from two seeds on; a "
            "percentile bootstrap over 3-5 seeds covers only 75-83% for its nominal 95% "
            "(docs/design.md, \"Intervals over few seeds\"). The best return is the PETS "
            "paper's statistic (the best episode within the headline's trials, a maximum); "
            f"the last {LAST} trials' mean is what a run delivers, over the last {LAST} of the "
            f"headline's trials. Verdicts: the {BASELINE} against the published figure, whose "
            f"interval is widened on both sides by the figure's reading precision{_precisions(h)}, "
            "the "
            f"{HYBRID} against the {BASELINE} by the paired difference over the seeds both "
            f"ran; *level* when the whole interval lies within ±{100 * LEVEL_SHARE:g}% of the "
            "reference's absolute value, *ahead* or *behind* when it lies wholly outside that "
            "margin, *inconclusive* when it straddles it (with the seeds the observed spread "
            "would need to decide) or has one seed. Planning dtypes are pooled: bfloat16 and "
            "float32 planning moved cartpole's best returns by less than the seeds' spread "
            "(within 8 on three seeds; docs/reproduction.md), and a record planned otherwise "
            "names its dtype in the archive.")


def headline_record(h: Headline) -> dict[str, Any]:
    """The headline's numbers and records, as ``headline.json`` keeps them."""
    return {f"{r.task}/{r.model}": {
        "records": [x.name for x in r.records],
        "best": None if r.best is None else [r.best.point, r.best.lo, r.best.hi],
        "verdict": r.word} for r in h.rows}


def headline_changes(old: dict[str, Any] | None, new: dict[str, Any]) -> list[str]:
    """One line per headline row whose records or numbers moved between two
    :func:`headline_record`; ``headline unchanged`` where none did."""
    if old is None:
        return ["headline written for the first time"]
    lines = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if a == b:
            continue
        if a is None or b is None:
            lines.append(f"headline {key}: {'added' if a is None else 'removed'}")
            continue
        added = [n for n in b["records"] if n not in a["records"]]
        gone = [n for n in a["records"] if n not in b["records"]]
        parts = [f"best {_triple(a['best'])} -> {_triple(b['best'])}"]
        if a["verdict"] != b["verdict"]:
            parts.append(f"verdict {a['verdict']} -> {b['verdict']}")
        if added:
            parts.append("records added: " + ", ".join(added))
        if gone:
            parts.append("records left: " + ", ".join(gone))
        lines.append(f"headline {key}: " + "; ".join(parts))
    return lines or ["headline unchanged"]


def _triple(v: Sequence[float | None] | None) -> str:
    if v is None:
        return "none"
    point, lo, hi = v
    return f"{point:.1f}" + ("" if lo is None or hi is None else f" [{lo:.1f}, {hi:.1f}]")


def cost_table(h: Headline) -> list[str]:
    """Per task and CPU where both models have headline records: each model's training
    seconds per trial, planning milliseconds per action and episode seconds, means over the
    records' MPC trials, and the epinet's ratio to the ensemble."""
    from runs.curate.verdict import mean_column

    by_task: dict[str, dict[str, Row]] = {}
    for r in h.rows:
        by_task.setdefault(r.task, {})[r.model] = r
    rows = []
    for task, models in by_task.items():
        cpus = set.intersection(*({x.cpu for x in m.records} for m in models.values()))
        for cpu in sorted(cpus):
            cells = {}
            for model, row in models.items():
                recs = [x for x in row.records if x.cpu == cpu]
                cells[model] = [mean_column(recs, c)
                                for c in ("train_s", "plan_ms_per_step", "episode_s")]
            base, mine = cells[BASELINE], cells[HYBRID]
            rows.append((task, cpu, *(f"{b:.1f} / {m:.1f} ({m / b:.2f}x)"
                                      for b, m in zip(base, mine))))
    return table(("task", "CPU", f"training s per trial, {BASELINE} / {HYBRID}",
                  "planning ms per action", "episode s"), rows)
