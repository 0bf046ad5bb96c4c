"""The headline's statistics, from the records :mod:`runs.curate.headline` selects: per task and
model the paper's statistic (mean over seeds of the best return within the headline's trials)
and the delivered one (mean return over its last 10 trials), each with its interval; per task
the paired difference epinet minus ensemble; across tasks the published-normalised scores'
mean and IQM and the probability that the epinet beats the ensemble; and a verdict word."""
from __future__ import annotations

import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from runs.curate.figures import best_within
from runs.curate.headline import HEADLINE_MODELS, HEADLINE_TRIALS, Selection
from runs.curate.records import Published, Record
from runs.curate.stats import (
    MIN_AGGREGATE_RUNS,
    Aggregate,
    Estimate,
    aggregate,
    mean_interval,
    paired_difference,
    probability_of_improvement,
    seeds_to_decide,
)

LAST = 10
"""The delivered statistic averages the returns of the last this many headline trials."""
LEVEL_SHARE = 0.10
"""Two figures are level when they differ by less than this share of the reference's absolute
value (the ensemble's for the epinet, the published figure's for the ensemble)."""
BASELINE, HYBRID = HEADLINE_MODELS


def best_at(record: Record, trials: int) -> float:
    """The paper's per-run statistic: the best MPC return of trials 1..``trials``."""
    best = best_within(record, trials)
    if best is None:
        raise ValueError(f"{record.name}: no MPC trial within {trials}")
    return best


def last_mean(record: Record, trials: int, last: int = LAST) -> float:
    """Mean return of trials ``trials - last + 1`` .. ``trials``: what the run delivers."""
    rets = [r for t, r in zip(record.trial, record.returns) if trials - last < t <= trials]
    return statistics.mean(rets)


def random_return(records: Sequence[Record]) -> float:
    """Mean return of the records' trial 0 (random actions): a random policy's score."""
    return statistics.mean(r.returns[r.trial.index(0)] for r in records if 0 in r.trial)


def verdict(diff: Estimate, margin: float, slack: float = 0.0) -> str:
    """``ahead``, ``behind`` or ``level`` where the interval of ``diff`` (this minus the
    reference), widened by ``slack`` on both sides (the reference's reading precision), lies
    wholly above ``margin``, below ``-margin`` or within ``±margin``; ``inconclusive`` where
    it straddles a margin, and ``inconclusive (n = k)`` where there are too few runs for an
    interval."""
    if not diff.has_interval:
        return f"inconclusive (n = {diff.n})"
    assert diff.lo is not None and diff.hi is not None
    lo, hi = diff.lo - slack, diff.hi + slack
    if lo > margin:
        return "ahead"
    if hi < -margin:
        return "behind"
    if -margin <= lo and hi <= margin:
        return "level"
    return "inconclusive"


@dataclass(frozen=True)
class Row:
    """One headline row: a task and model over its headline records."""

    task: str
    model: str
    trials: int
    records: tuple[Record, ...]
    best: Estimate | None
    """Mean over seeds of the best return within ``trials``; None without records."""
    last: Estimate | None
    """Mean over seeds of the mean return of the last :data:`LAST` of ``trials``."""
    published: Published | None
    against: str
    """What the verdict compares with: ``published`` or the baseline model."""
    diff: Estimate | None
    """This row's statistic minus the reference's (paired by seed against the baseline)."""
    word: str
    margin: float = 0.0
    """The ± margin of *level* the verdict used (:data:`LEVEL_SHARE` of the reference)."""
    seeds_needed: int | None = None
    """For an undecided verdict: the seeds the observed per-seed spread would need for an
    interval that decides at :attr:`margin`; None where decided, or where no count would."""

    @property
    def seeds(self) -> tuple[int, ...]:
        return tuple(r.seed for r in self.records)

    @property
    def dtypes(self) -> tuple[str, ...]:
        return tuple(sorted({r.dtype for r in self.records}))

    @property
    def cpus(self) -> tuple[str, ...]:
        return tuple(sorted({r.cpu for r in self.records}))


@dataclass(frozen=True)
class Difference:
    """A task's paired difference, epinet minus ensemble, over the seeds both ran."""

    task: str
    seeds: tuple[int, ...]
    best: Estimate
    last: Estimate
    margin_best: float = 0.0
    """±:data:`LEVEL_SHARE` of the ensemble's mean best return over these seeds."""
    margin_last: float = 0.0
    """The same of its last-:data:`LAST` mean."""
    seeds_best: int | None = None
    """Seeds the observed spread of the best-return differences would need to decide at
    :attr:`margin_best` (:func:`runs.curate.stats.seeds_to_decide`); None once decided, or
    where no count would."""
    seeds_last: int | None = None
    """The same for the last-:data:`LAST` differences."""


@dataclass(frozen=True)
class Headline:
    """Everything the headline table and the verdict page show."""

    rows: tuple[Row, ...]
    differences: tuple[Difference, ...]
    aggregates: dict[str, Aggregate]
    """By model: published-normalised best returns over the tasks with :data:`MIN_AGGREGATE_RUNS` seeds
    of both models."""
    improvement: Estimate | None
    """P(epinet > ensemble) on those tasks' normalised scores; None without such a task."""
    random: dict[str, float]
    """Per task, the random policy's return the normalisation uses."""


def headline(selection: Selection, published: Mapping[str, Published]) -> Headline:
    """The statistics of ``selection``'s headline rows."""
    rows: list[Row] = []
    diffs: list[Difference] = []
    by_seed: dict[tuple[str, str], dict[int, float]] = {}
    for task in sorted({t for t, _ in selection.rows}):
        trials = HEADLINE_TRIALS[task]
        fig = published.get(task)
        for model in HEADLINE_MODELS:
            recs = selection.rows[task, model]
            by_seed[task, model] = {r.seed: best_at(r, trials) for r in recs}
        base = by_seed[task, BASELINE]
        for model in HEADLINE_MODELS:
            recs = selection.rows[task, model]
            best = mean_interval([best_at(r, trials) for r in recs]) if recs else None
            last = mean_interval([last_mean(r, trials) for r in recs]) if recs else None
            diff, against, word, margin, needed = None, "", "no runs", 0.0, None
            if model == BASELINE and fig is not None and best is not None:
                against, margin = "published", LEVEL_SHARE * abs(fig.ret)
                diff = _shifted(best, fig.ret)
                word = verdict(diff, margin, fig.precision)
                needed = _needed(word, [best_at(r, trials) - fig.ret for r in recs], margin,
                                 fig.precision)
            elif model != BASELINE and recs and set(base) & set(by_seed[task, model]):
                against = BASELINE
                mine = by_seed[task, model]
                common = sorted(set(base) & set(mine))
                diff = paired_difference(mine, base)
                margin = LEVEL_SHARE * abs(statistics.mean(base[s] for s in common))
                word = verdict(diff, margin)
                needed = _needed(word, [mine[s] - base[s] for s in common], margin)
            elif recs:
                word = "no reference"
            rows.append(Row(task, model, trials, recs, best, last, fig, against, diff, word,
                            margin, needed))
        common = sorted(set(base) & set(by_seed[task, HYBRID]))
        if common:
            lasts = {m: {r.seed: last_mean(r, trials) for r in selection.rows[task, m]}
                     for m in HEADLINE_MODELS}
            d_best = [by_seed[task, HYBRID][s] - base[s] for s in common]
            d_last = [lasts[HYBRID][s] - lasts[BASELINE][s] for s in common]
            m_best = LEVEL_SHARE * abs(statistics.mean(base[s] for s in common))
            m_last = LEVEL_SHARE * abs(statistics.mean(lasts[BASELINE][s] for s in common))
            e_best = paired_difference(by_seed[task, HYBRID], base)
            e_last = paired_difference(lasts[HYBRID], lasts[BASELINE])
            diffs.append(Difference(
                task, tuple(common), e_best, e_last, m_best, m_last,
                _needed(verdict(e_best, m_best), d_best, m_best),
                _needed(verdict(e_last, m_last), d_last, m_last)))
    random = {t: random_return([r for m in HEADLINE_MODELS for r in selection.rows[t, m]])
              for t in {t for t, _ in selection.rows}
              if any(selection.rows[t, m] for m in HEADLINE_MODELS)}
    normalised = {
        m: {t: [(v - random[t]) / (published[t].ret - random[t]) for v in by_seed[t, m].values()]
            for t in sorted(random) if t in published
            and all(len(by_seed[t, k]) >= MIN_AGGREGATE_RUNS for k in HEADLINE_MODELS)}
        for m in HEADLINE_MODELS}
    aggregates = {m: aggregate(s) for m, s in normalised.items() if s}
    improvement = (probability_of_improvement(normalised[HYBRID], normalised[BASELINE])
                   if normalised[HYBRID] else None)
    return Headline(tuple(rows), tuple(diffs), aggregates, improvement, random)


def _needed(word: str, per_seed: Sequence[float], margin: float,
            slack: float = 0.0) -> int | None:
    """:func:`seeds_to_decide` for an undecided ``word``; None for a decided one."""
    if not word.startswith("inconclusive"):
        return None
    return seeds_to_decide(per_seed, margin, slack)


def _shifted(e: Estimate, by: float) -> Estimate:
    """``e`` minus a constant."""
    lo = None if e.lo is None else e.lo - by
    hi = None if e.hi is None else e.hi - by
    return Estimate(e.point - by, lo, hi, e.n)
