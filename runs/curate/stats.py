"""Interval estimates over few runs.

Per task (a mean over seeds, a paired difference between two models on the same seeds, a
learning curve's band): Student's t interval on the per-seed values. With 3-10 seeds a
percentile bootstrap can only resample those few values; at n = 3 its "95%" interval is, in
nearly every draw, the smallest and largest seed, which covers the true mean about 75% of the
time (83% at n = 5), while the t interval holds its 95% for roughly normal per-seed values at
any n (DESIGN notes section 14; ``tests/test_interval_coverage.py`` simulates it).

Across tasks (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice", with
their library ``rliable``): the mean and interquartile mean of published-normalised scores
and the probability of improvement, each with a stratified-bootstrap interval (percentile
method), where runs are resampled within each task; there the bootstrap pools many runs.

``rliable`` 1.2.0's bootstraps draw their indices from NumPy's *global* generator
(``StratifiedBootstrap.update_indices`` calls ``np.random.choice``), whatever ``random_state``
says; every bootstrap here seeds that generator with :data:`SEED` and restores its state after,
so a report is the same each time it is written and leaves no trace on the caller's draws.
"""
from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

CONFIDENCE = 0.95
"""Coverage of every interval."""
PER_TASK_METHOD = "Student-t"
"""How the per-task intervals are made, as the tables name it."""
AGGREGATE_METHOD = "stratified bootstrap"
"""How the across-task intervals are made, as the tables name it."""
REPS = 10_000
"""Bootstrap replications per across-task interval (``rliable``'s default is 50,000; the
interval's ends move by less than the table's last digit between the two)."""
SEED = 0
"""The seed of the bootstrap's draws."""
POI_REPS = 2_000
"""Replications for the probability of improvement, whose statistic (a Mann-Whitney U test per
task, in SciPy) costs about a millisecond each."""
MIN_RUNS = 2
"""Fewer runs than this get no per-task interval: one value has no spread."""
MIN_AGGREGATE_RUNS = 3
"""A task joins the across-task bootstrap only with at least this many runs of each model:
resampling one or two runs says nothing."""
MAX_SEEDS = 1000
""":func:`seeds_to_decide` stops looking beyond this many seeds."""


def t_quantile(n: int, confidence: float = CONFIDENCE) -> float:
    """The two-sided Student-t quantile ``t(1 - (1 - confidence) / 2, n - 1)`` for ``n``
    values."""
    from scipy import stats  # only when an interval is drawn

    return float(stats.t.ppf(0.5 + confidence / 2, n - 1))


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its 95% interval over ``n`` runs; ``lo``/``hi`` are None where
    there are too few runs for one."""

    point: float
    lo: float | None
    hi: float | None
    n: int

    @property
    def has_interval(self) -> bool:
        return self.lo is not None and self.hi is not None

    def text(self, fmt: str = ".1f") -> str:
        """``179.9 [179.1, 180.5]``, or the point alone without an interval."""
        if not self.has_interval:
            return f"{self.point:{fmt}}"
        return f"{self.point:{fmt}} [{self.lo:{fmt}}, {self.hi:{fmt}}]"


@contextlib.contextmanager
def _seeded() -> Iterator[None]:
    state = np.random.get_state()
    np.random.seed(SEED)
    try:
        yield
    finally:
        np.random.set_state(state)


def _interval(scores: np.ndarray | list[np.ndarray], func: Callable[..., np.ndarray],
              reps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``rliable``'s point estimate and ``[2, ...]`` interval of ``func`` over ``scores``: one
    ``[runs, tasks]`` matrix (runs resampled within each column), or a list of matrices each
    resampled on its own (tasks with different numbers of runs)."""
    from rliable import library as rly  # imports scipy and arch: only when an interval is drawn

    with _seeded():
        points, intervals = rly.get_interval_estimates(
            {"x": scores}, func, reps=reps or REPS, confidence_interval_size=CONFIDENCE)
    return np.asarray(points["x"], dtype=float), np.asarray(intervals["x"], dtype=float)


def mean_interval(values: Sequence[float]) -> Estimate:
    """Mean of ``values`` (one per run of one task) and its Student-t interval,
    ``mean ± t(n - 1) * sd / sqrt(n)``; no interval with fewer than :data:`MIN_RUNS` values.
    ``ValueError`` on a value that is not finite: no table may show one."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("no values: nothing to estimate")
    if not np.isfinite(x).all():
        raise ValueError(f"a value is not finite: {x.tolist()}")
    point = float(x.mean())
    if x.size < MIN_RUNS:
        return Estimate(point, None, None, int(x.size))
    half = t_quantile(x.size) * float(x.std(ddof=1)) / math.sqrt(x.size)
    return Estimate(point, point - half, point + half, int(x.size))


def paired_difference(x: Mapping[int, float], y: Mapping[int, float]) -> Estimate:
    """Mean over the seeds both have of ``x[seed] - y[seed]`` (a paired design: the same seed
    drives both runs), with its Student-t interval."""
    seeds = sorted(set(x) & set(y))
    if not seeds:
        raise ValueError("no seed in common: nothing to pair")
    return mean_interval([x[s] - y[s] for s in seeds])


def seeds_to_decide(values: Sequence[float], margin: float, slack: float = 0.0) -> int | None:
    """How many seeds the observed spread of ``values`` (per-seed differences from a
    reference) would need for a Student-t interval that decides against ``±margin``: one that
    lies wholly within it (*level*) when the mean is inside, wholly beyond it (*ahead* or
    *behind*) when outside. ``slack`` widens the interval on both sides (the reference's own
    reading precision). ``MAX_SEEDS + 1`` when more than :data:`MAX_SEEDS` would be needed;
    None when no number would do (the mean sits on the margin, within ``slack``, or there is
    no spread to scale)."""
    x = np.asarray(values, dtype=float)
    if x.size < MIN_RUNS:
        return None
    mean, sd = float(x.mean()), float(x.std(ddof=1))
    room = abs(margin - abs(mean)) - slack  # how far the interval may reach each way
    if room <= 0 or sd == 0:
        return None
    for n in range(MIN_RUNS, MAX_SEEDS + 1):
        if t_quantile(n) * sd / math.sqrt(n) < room:
            return n
    return MAX_SEEDS + 1


def curve_band(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per column of ``curves`` ``[runs, trials]``: the mean over runs and the ends of its
    Student-t interval; with fewer than :data:`MIN_RUNS` runs the band is the runs' min and
    max."""
    curves = np.asarray(curves, dtype=float)
    mean = curves.mean(axis=0)
    n = curves.shape[0]
    if n < MIN_RUNS:
        return mean, curves.min(axis=0), curves.max(axis=0)
    half = t_quantile(n) * curves.std(axis=0, ddof=1) / math.sqrt(n)
    return mean, mean - half, mean + half


@dataclass(frozen=True)
class Aggregate:
    """Scores aggregated over tasks: the mean of the per-task means, and the interquartile
    mean of all runs pooled, each with its stratified-bootstrap interval (runs resampled
    within their task)."""

    mean: Estimate
    iqm: Estimate
    tasks: tuple[str, ...]


def aggregate(scores: Mapping[str, Sequence[float]]) -> Aggregate:
    """:class:`Aggregate` of ``{task: normalised score per run}``."""
    from rliable import metrics

    tasks = tuple(scores)
    arrays = [np.asarray(scores[t], dtype=float).reshape(-1, 1) for t in tasks]
    n = min(a.shape[0] for a in arrays)

    def both(*parts: np.ndarray) -> np.ndarray:
        return np.array([np.mean([p.mean() for p in parts]),
                         metrics.aggregate_iqm(np.concatenate([p.ravel() for p in parts]))])

    point, ci = _interval(arrays, both)
    runs = sum(a.shape[0] for a in arrays)

    def estimate(i: int) -> Estimate:
        if n < MIN_AGGREGATE_RUNS:
            return Estimate(float(point[i]), None, None, runs)
        return Estimate(float(point[i]), float(ci[0, i]), float(ci[1, i]), runs)

    return Aggregate(estimate(0), estimate(1), tasks)


def probability_of_improvement(x: Mapping[str, Sequence[float]],
                               y: Mapping[str, Sequence[float]]) -> Estimate:
    """P(X > Y) averaged over the tasks both have (``rliable.metrics.
    probability_of_improvement``, a Mann-Whitney U statistic per task), with its interval
    (every model's runs of every task resampled on their own)."""
    from rliable import metrics

    tasks = [t for t in x if t in y]
    arrays = [np.asarray(d[t], dtype=float).reshape(-1, 1) for t in tasks for d in (x, y)]

    def poi(*parts: np.ndarray) -> np.ndarray:
        return np.array([np.mean([metrics.probability_of_improvement(parts[i], parts[i + 1])
                                  for i in range(0, len(parts), 2)])])

    point, ci = _interval(arrays, poi, POI_REPS)  # read here: tests may lower it
    n = min(a.shape[0] for a in arrays)
    if n < MIN_AGGREGATE_RUNS:
        return Estimate(float(point[0]), None, None, n)
    return Estimate(float(point[0]), float(ci[0, 0]), float(ci[1, 0]), n)
