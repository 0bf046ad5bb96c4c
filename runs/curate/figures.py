"""The figures the report shows, worked out from :class:`runs.curate.records.Record`: a run's
best return and its returns at set trials, the summary of a preset's runs over seeds, and
where a run cut short of the published trials points."""
from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

from runs.curate.records import Published, Record

AT_TRIALS = (10, 25, 50, 100)
"""Trials whose return the per-run tables show."""


@dataclass(frozen=True)
class RunSummary:
    """The figures of one run (MPC trials only: trial 0 is random actions)."""

    record: Record
    best: float | None
    best_trial: int | None
    at: dict[int, float | None]
    """Return at each of ``AT_TRIALS``; None where the run did not get there."""
    trials: int
    wall_s: float


@dataclass(frozen=True)
class GroupSummary:
    """The runs of one (task, model, preset) over seeds, beside the published figure."""

    task: str
    model: str
    """The model as the tables name it (:attr:`runs.curate.records.Record.label`): its name
    and what sets its runs apart from plain PETS (``epinet, β=1``)."""
    preset: str
    """``fast`` or ``paper``."""
    seeds: tuple[int, ...]
    """The runs' seeds, in the order of the fields below."""
    trials: tuple[int, ...]
    """MPC trials each run made."""
    best: tuple[float, ...]
    """Best return of each run with an MPC trial."""
    published: Published | None
    best_within_published: tuple[float, ...]
    """Best return of each run within the published figure's trials (what the check uses)."""
    other_length: int | None = None
    """An episode length of these runs other than the task's (the published figure's), or
    None: a return over other episodes is not comparable with the figure."""

    @property
    def best_mean(self) -> float | None:
        return statistics.mean(self.best) if self.best else None

    @property
    def reached(self) -> bool | None:
        """Mean best return within the published trials >= published minus tolerance."""
        if self.published is None or not self.best_within_published or self.other_length:
            return None
        return statistics.mean(self.best_within_published) >= self.published.target


def run_summary(record: Record) -> RunSummary:
    """Best return and its trial, the returns at ``AT_TRIALS``, trials run and wall time."""
    mpc = [(t, r) for t, r in zip(record.trial, record.returns) if t >= 1]
    best_trial, best = max(mpc, key=lambda tr: tr[1]) if mpc else (None, None)
    by_trial = dict(zip(record.trial, record.returns))
    return RunSummary(record, best, best_trial, {n: by_trial.get(n) for n in AT_TRIALS},
                      trials=record.meta.trials, wall_s=record.meta.wall_s)


def best_within(record: Record, trials: int) -> float | None:
    """Best MPC return of trials 1..``trials``."""
    rets = [r for t, r in zip(record.trial, record.returns) if 1 <= t <= trials]
    return max(rets) if rets else None


def best_so_far(record: Record) -> tuple[list[int], list[float]]:
    """Trials 1.. and the best MPC return up to each."""
    xs: list[int] = []
    ys: list[float] = []
    for t, r in zip(record.trial, record.returns):
        if t >= 1:
            xs.append(t)
            ys.append(r if not ys else max(ys[-1], r))
    return xs, ys


def short_of(best: float | None, target: float) -> bool:
    """A run with no MPC trial yet, or whose best return is below ``target``."""
    return best is None or best < target


@dataclass(frozen=True)
class Projection:
    """Where a run cut short of the published trials points: a line ``a + b ln(trial)``
    through the last half of its best-so-far curve."""

    from_trial: int
    """First trial of the fit (the last half of the trials run)."""
    per_doubling: float
    """``b ln 2``: the best return gained per doubling of the trials, on the fitted line."""
    at: int
    """The trial projected to (the published figure's)."""
    projected: float
    """The line's value at trial ``at``."""


PROJECTION_MIN_TRIALS = 6
"""Fewer MPC trials than this are too few to draw a line through the last half of."""


def projection(record: Record, to_trial: int) -> Projection | None:
    """The best-so-far line of ``record`` projected to ``to_trial``; ``None`` when the run
    already got there or has fewer than :data:`PROJECTION_MIN_TRIALS` MPC trials. A learning
    curve bends, so this says where the run is heading, not where it will land."""
    xs, ys = best_so_far(record)
    if len(xs) < PROJECTION_MIN_TRIALS or xs[-1] >= to_trial:
        return None
    half = len(xs) // 2
    slope, intercept = statistics.linear_regression([math.log(x) for x in xs[half:]], ys[half:])
    return Projection(xs[half], slope * math.log(2), to_trial,
                      intercept + slope * math.log(to_trial))


def groups(records: Sequence[Record]) -> dict[tuple[str, str, str], list[Record]]:
    """``records`` by (task, label, preset), in their order: the runs that are one experiment
    over seeds."""
    found: dict[tuple[str, str, str], list[Record]] = {}
    for r in records:
        found.setdefault((r.task, r.label, r.preset), []).append(r)
    return found


def summary_rows(records: Sequence[Record], published: dict[str, Published]) -> list[GroupSummary]:
    """One summary per (task, model, preset), in the order of ``records``."""
    out = []
    for (task, model, preset), runs in groups(records).items():
        fig = published.get(task)
        sums = [run_summary(r) for r in runs]
        within = [] if fig is None else [best_within(r, fig.trials) for r in runs]
        out.append(GroupSummary(
            task=task, model=model, preset=preset, seeds=tuple(r.seed for r in runs),
            trials=tuple(s.trials for s in sums),
            best=tuple(s.best for s in sums if s.best is not None), published=fig,
            best_within_published=tuple(b for b in within if b is not None),
            other_length=_other_length(task, runs)))
    return out


def _other_length(task: str, runs: Sequence[Record]) -> int | None:
    """The first episode length of ``runs`` that is not ``task``'s own; None where all are
    (or the task is not a registered one)."""
    from pets_torch.tasks import TASKS  # torch: only when records are summarised

    if task not in TASKS:
        return None
    own = TASKS[task].factory().episode_length
    return next((int(n) for r in runs if (n := r.config.get("episode_length")) is not None
                 and int(n) != own), None)
