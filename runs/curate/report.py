"""``python -m runs.report``: ``docs/results.md``, a plot per task and the README's results
summary, all from the records ``python -m runs.record`` keeps under ``docs/results``.

Every number comes from a record (or the published figures in tests/data), none by hand.
"""
from __future__ import annotations

import csv
import json
import math
import os
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence, cast

from runs.argtypes import CleanParser
from runs.curate.record import (
    DEFAULT_DEST,
    RUN_JSON,
    Machine,
    RecordError,
    RunMeta,
    planner_settings,
)
from runs.drive.summary import summarise
from runs.launch.names import optimizer_of
from runs.rundir import CONFIG, PUBLISHED, TRIALS, RunFileError, jsonable, read_json

AT_TRIALS = (10, 25, 50, 100)
"""Trials whose return the per-run tables show."""
MARKERS = ("<!-- results-summary:start -->", "<!-- results-summary:end -->")
DASH = "–"


@dataclass(frozen=True)
class Published:
    """A published PETS figure: best-so-far return within ``trials`` (read off a plot)."""

    ret: float
    trials: int
    tolerance: float
    """How far below ``ret`` a reproduction may land and still count."""
    source: str

    @property
    def target(self) -> float:
        return self.ret - self.tolerance


@dataclass(frozen=True)
class Record:
    """One recorded run: its settings, its per-trial returns and ``run.json``."""

    path: Path
    task: str
    model: str
    preset: str
    seed: int
    propagation: str | None
    bonus: float
    optimizer: str
    """``cem`` or ``icem`` (from the planner's CEM settings)."""
    trials_planned: int | None
    trial: tuple[int, ...]
    """Trial numbers, 0 = the random-action rollout."""
    returns: tuple[float, ...]
    meta: RunMeta
    drift: str = ""
    """How the record's planner differs from today's preset of the same name (e.g.
    ``population 200``); empty when it plans as today's preset does."""
    dtype: str = "float32"
    """The model's planning dtype (``float32`` for records from before it was a setting)."""

    @property
    def planner_drift(self) -> str:
        """:attr:`drift` without the planning dtype: what makes two models' runs different
        experiments, rather than the same experiment at another precision."""
        return ", ".join(d for d in self.drift.split(", ") if d and not d.startswith("dtype "))

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def label(self) -> str:
        """The model as the tables name it: model, and what sets it apart from plain PETS."""
        parts = [self.model]
        if self.optimizer != "cem":
            parts.append(self.optimizer)
        if self.propagation not in (None, "tsinf"):
            parts.append(self.propagation)
        if self.bonus:
            parts.append(f"β={self.bonus:g}")
        if self.drift:
            parts.append(self.drift)
        return ", ".join(parts)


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
    preset: str
    seeds: tuple[int, ...]
    trials: tuple[int, ...]
    best: tuple[float, ...]
    """Best return of each run with an MPC trial."""
    published: Published | None
    best_within_published: tuple[float, ...]
    """Best return of each run within the published figure's trials (what the check uses)."""

    @property
    def best_mean(self) -> float | None:
        return statistics.mean(self.best) if self.best else None

    @property
    def reached(self) -> bool | None:
        """Mean best return within the published trials >= published minus tolerance."""
        if self.published is None or not self.best_within_published:
            return None
        return statistics.mean(self.best_within_published) >= self.published.target


def load_published(path: Path = PUBLISHED) -> dict[str, Published]:
    """The published figures by task."""
    data = json.loads(path.read_text())
    return {task: Published(float(v["return"]), int(v["trials"]), float(v["tolerance"]),
                            str(v.get("source", "")))
            for task, v in data.items() if not task.startswith("_")}


def preset_drift(config: dict) -> str:
    """The planner settings (:data:`runs.curate.record.PLANNER_SETTINGS`, and the model's planning
    dtype) in which a record's ``config.json`` differs from today's preset of the same name
    and optimiser, as ``population 200, particles 10``; empty when they agree (or the
    task has no preset today). Command-line overrides count as differences too: the tables
    keep such runs apart from the preset's."""
    from runs.launch.presets import get_preset  # imports torch: only when records are read
    planner = config.get("planner") or {}
    try:
        preset = get_preset(config["task"], config["preset"])
    except (KeyError, ValueError):
        return ""
    today = {"planner": {**jsonable(preset.planner),
                         "cem": jsonable(preset.optimizer(optimizer_of(planner.get("cem") or {})))}}
    if config.get("model") in ("ensemble", "epinet"):
        today["model_config"] = jsonable(getattr(preset, config["model"]))
    now = planner_settings(today)
    diffs = [f"{label} {value}" for label, value in planner_settings(config).items()
             if value != now.get(label)]
    return ", ".join(diffs)


def load_record(path: Path) -> Record:
    """The record in ``path``; ``RecordError`` (one line naming the file where one is at fault)
    if a file is missing or unreadable."""
    try:  # read as data: records are committed by anyone
        config, data = read_json(path / CONFIG), read_json(path / RUN_JSON)
    except RunFileError as err:
        raise RecordError(str(err)) from None
    try:
        meta = RunMeta.from_json(data)
    except (KeyError, TypeError, ValueError) as err:
        raise RecordError(f"{path / RUN_JSON}: not a run record ({type(err).__name__}: "
                          f"{err})") from None
    try:
        with (path / TRIALS).open(newline="") as f:
            rows = list(csv.DictReader(f))
        planner = config.get("planner") or {}
        return Record(
            path=path, task=config["task"], model=config["model"], preset=config["preset"],
            seed=int(config["seed"]), propagation=planner.get("propagation"),
            bonus=float(planner.get("epistemic_bonus") or 0.0),
            optimizer=optimizer_of(planner.get("cem") or {}),
            trials_planned=config.get("trials"),
            trial=tuple(int(r["trial"]) for r in rows),
            returns=tuple(float(r["return"]) for r in rows), meta=meta,
            drift=preset_drift(config),
            dtype=str((config.get("model_config") or {}).get("inference_dtype", "float32")),
        )
    except (OSError, KeyError, TypeError, ValueError) as err:
        raise RecordError(f"{path}: not a readable record ({type(err).__name__}: {err})") from None


def load_records(root: Path = DEFAULT_DEST) -> list[Record]:
    """Every record under ``root/<task>/<run>/``, by task, model, preset, seed and name."""
    if not root.is_dir():
        raise RecordError(f"{root}: no such directory of records")
    records = [load_record(run) for task in sorted(root.iterdir()) if task.is_dir()
               for run in sorted(task.iterdir())
               if run.is_dir() and not run.name.startswith(".")]  # ".x.tmp": a record being made
    return sorted(records, key=lambda r: (r.task, r.label, r.preset, r.seed, r.name))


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


def _groups(records: Sequence[Record]) -> dict[tuple[str, str, str], list[Record]]:
    groups: dict[tuple[str, str, str], list[Record]] = {}
    for r in records:
        groups.setdefault((r.task, r.label, r.preset), []).append(r)
    return groups


def summary_rows(records: Sequence[Record], published: dict[str, Published]) -> list[GroupSummary]:
    """One summary per (task, model, preset), in the order of ``records``."""
    out = []
    for (task, model, preset), runs in _groups(records).items():
        fig = published.get(task)
        sums = [run_summary(r) for r in runs]
        within = [] if fig is None else [best_within(r, fig.trials) for r in runs]
        out.append(GroupSummary(
            task=task, model=model, preset=preset, seeds=tuple(r.seed for r in runs),
            trials=tuple(s.trials for s in sums),
            best=tuple(s.best for s in sums if s.best is not None), published=fig,
            best_within_published=tuple(b for b in within if b is not None)))
    return out


# Formatting ---------------------------------------------------------------------------------

def _num(value: float | None) -> str:
    return DASH if value is None else f"{value:.1f}"


def _span(values: Sequence[float], fmt: str = ".1f") -> str:
    """``a`` or ``a–b``."""
    if not values:
        return DASH
    lo, hi = min(values), max(values)
    return f"{lo:{fmt}}" if lo == hi else f"{lo:{fmt}}{DASH}{hi:{fmt}}"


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
        return _num(g.best[0])
    return f"{g.best_mean:.1f} ({min(g.best):.1f}{DASH}{max(g.best):.1f})"


def _published_cell(fig: Published | None) -> str:
    return DASH if fig is None else f"{fig.ret:g} in {fig.trials} trials"


def _check_cell(g: GroupSummary) -> str:
    fig = g.published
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
    if r.meta.restarted:
        notes.append("cut off and restarted from trial 0")
    if r.trials_planned is not None and r.meta.trials < r.trials_planned:
        notes.append(f"{r.meta.trials} of {r.trials_planned} planned trials when recorded")
    return "; ".join(notes) or DASH


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


# Outputs ------------------------------------------------------------------------------------

def plot_task(task: str, records: Sequence[Record], fig: Published | None, path: Path) -> Path:
    """Best-so-far return vs trial per model: mean and min-max band over seeds up to the
    shortest run, each longer run on alone; the published figure as a horizontal line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    figure, ax = plt.subplots(figsize=(7, 4.5))
    for (_, model, preset), runs in _groups(records).items():
        curves = [best_so_far(r) for r in runs if len(r.trial) > 1]
        if not curves:
            continue
        n = min(len(xs) for xs, _ in curves)
        arr = np.array([ys[:n] for _, ys in curves])
        x = np.asarray(curves[0][0][:n])
        line, = ax.plot(x, arr.mean(0), label=f"{model} ({preset}), mean of {len(curves)}")
        ax.fill_between(x, arr.min(0), arr.max(0), color=line.get_color(), alpha=0.2)
        longer = [(xs, ys) for xs, ys in curves if len(xs) > n]
        for i, (xs, ys) in enumerate(longer):  # past the shortest run a mean would jump
            ax.plot(xs[n - 1:], ys[n - 1:], ":", color=line.get_color(), alpha=0.7,
                    label=f"{model} ({preset}), single seeds past trial {x[-1]}" if i == 0 else None)
    if fig is not None:
        ax.axhline(fig.ret, color="black", ls="--", lw=1,
                   label=f"published: {fig.ret:g} in {fig.trials} trials")
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("trial")
    ax.set_ylabel("best return so far (MPC trials)")
    ax.set_title(f"{task}: mean and min-max over seeds")
    ax.grid(alpha=0.3)
    ax.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def _short_of(best: float | None, target: float) -> bool:
    """A run with no MPC trial yet, or whose best return is below ``target``."""
    return best is None or best < target


def _rel(path: Path, start: Path) -> str:
    return Path(os.path.relpath(path.resolve(), start.resolve())).as_posix()


def render_report(records: Sequence[Record], published: dict[str, Published],
                  plots: dict[str, Path], out: Path) -> str:
    """The markdown of ``docs/results.md``; ``plots`` maps tasks to their plot files."""
    groups = summary_rows(records, published)
    lines = ["# Results", "",
             "Written by `python -m runs.report` from the records made by `python -m runs.record "
             "RUN_DIR` (config.json, trials.csv, learning_curve.png and run.json per run); do not "
             "edit by hand. Returns are of MPC trials (trial 0, random actions, is left out). "
             "Published figures are read off the PETS paper's plots "
             "(`tests/data/published_pets.json`); the check compares the mean over seeds of the "
             "best return within the published trials with the published return minus its "
             "tolerance. Wall times are as the runs saw them, including whatever else shared "
             "the machine, which run.json does not record (docs/benchmarks.md has idle-machine "
             "costs). A run whose planner differs from today's preset of its name says how in "
             "its model column (e.g. `population 200`) and is kept apart from the preset's "
             "runs. What was found out about the runs: docs/reproduction.md.", "", "## Summary", ""]
    lines += _table(
        ("task", "model", "preset", "seeds", "trials", "best return mean (min–max)",
         "published", "check (mean vs published − tolerance)"),
        [(g.task, g.model, g.preset, f"{len(g.seeds)} ({', '.join(map(str, g.seeds))})",
          _span(g.trials, "d"), _best_cell(g), _published_cell(g.published), _check_cell(g))
         for g in groups])
    by_task: dict[str, list[Record]] = {}
    for r in records:
        by_task.setdefault(r.task, []).append(r)
    for task, runs in by_task.items():
        fig = published.get(task)
        lines += ["", f"## {task}", ""]
        if fig is not None:
            lines += [f"Published: {fig.ret:g} within {fig.trials} trials, tolerance "
                      f"{fig.tolerance:g} ({fig.source}).", ""]
        if task in plots:
            lines += [f"![{task}: best return so far per trial]({_rel(plots[task], out.parent)})", ""]
        pub_ret = DASH if fig is None else f"{fig.ret:g}"
        pub_trials = DASH if fig is None else str(fig.trials)
        rows = []
        for r in runs:
            s = run_summary(r)
            best = DASH if s.best is None else f"{s.best:.1f} (trial {s.best_trial})"
            rows.append((f"[{r.name}]({_rel(r.path, out.parent)}/)", r.label, r.preset,
                         str(r.seed), best, pub_ret, *(_num(s.at[n]) for n in AT_TRIALS),
                         str(s.trials), pub_trials, _duration(s.wall_s)))
        lines += _table(("run", "model", "preset", "seed", "best return (trial)", "published",
                         *(f"return at trial {n}" for n in AT_TRIALS), "trials run",
                         "published trials", "wall time"), rows)
        short = [r for r in runs if fig is not None and _short_of(run_summary(r).best, fig.target)]
        # no run is short of a missing figure: fig is set wherever this reads it
        heading = [(r, p) for r in short
                   if (p := projection(r, fig.trials)) is not None]  # type: ignore[union-attr]
        if heading:
            assert fig is not None
            lines += ["", f"Where the runs short of both {fig.trials} trials and the target "
                      f"({fig.target:g}) point: a straight line through the last half of each "
                      "one's best-so-far curve against ln(trial), carried to trial "
                      f"{fig.trials}. Learning curves bend and level off, so read it as a "
                      "direction, not a forecast.", ""]
            rows = []
            for r, p in heading:
                s = run_summary(r)
                rows.append((r.name, str(s.trials), _num(s.best), str(p.from_trial),
                             f"{p.per_doubling:+.1f}", f"{p.projected:.1f}", pub_ret))
            lines += _table(("run", "trials run", "best so far", "line fitted from trial",
                             "gain per doubling of trials", f"line at trial {fig.trials}",
                             "published"), rows)
        lines += ["", "Provenance:", ""]
        lines += _table(("run", "commit", "recorded (UTC)", "last trial (UTC)", "machine",
                         "torch threads", "notes"),
                        [(r.name, _commit_cell(r.meta), r.meta.date, r.meta.last_trial_at,
                          _machine_cell(r.meta.machine), _threads_cell(r.meta), _notes_cell(r))
                         for r in runs])
    hybrid = hybrid_section(records, published)
    if hybrid:
        lines += ["", "## The hybrid (JAX epinet through DLPack) against the ensemble"] + hybrid
    return "\n".join(lines) + "\n"


HYBRID_TRIALS = (1, 5, 10, 25, 50, 100)
"""Trials at which the hybrid section shows held-out NLL and epistemic JSD."""
LEVEL_SHARE = 0.10
"""The epinet is "level" when its best return is within this share (of the absolute value) of
the ensemble's."""


def _column_at(record: Record, column: str, trial: int) -> float | None:
    with (record.path / TRIALS).open(newline="") as f:
        for row in csv.DictReader(f):
            if int(row["trial"]) == trial and row.get(column):
                return float(row[column])
    return None


def _mean_at(records: Sequence[Record], column: str, trial: int) -> float | None:
    values = [v for r in records if (v := _column_at(r, column, trial)) is not None]
    return statistics.mean(values) if values else None


_PREPOSITION = {"ahead": " of", "level": " with", "behind": ""}
"""How each verdict reads before "the ensemble"."""


def verdict(epinet_best: float, ensemble_best: float) -> str:
    """``ahead``, ``level`` or ``behind``: the epinet's mean best return against the ensemble's,
    level within ``LEVEL_SHARE`` of the ensemble's absolute value."""
    margin = LEVEL_SHARE * abs(ensemble_best)
    if epinet_best > ensemble_best + margin:
        return "ahead"
    return "level" if epinet_best >= ensemble_best - margin else "behind"


def hybrid_section(records: Sequence[Record], published: dict[str, Published]) -> list[str]:
    """Markdown comparing the hybrid (epinet) with the ensemble wherever both were recorded
    with the same task, preset, optimiser and no bonus: ``runs.compare``'s table over the
    records, per-trial costs, held-out NLL and epistemic JSD by trial, and a one-line verdict:
    the mean best return within the most trials that both models reached, over the runs that
    reached them. Runs on different CPUs are compared apart (their times and float kernels
    differ), the CPU named in the heading when the records span more than one."""
    pairs: dict[tuple[str, str, str, str, str], dict[str, list[Record]]] = {}
    for r in records:
        if r.bonus == 0 and r.propagation in (None, "tsinf"):
            key = (r.task, r.preset, r.optimizer, r.planner_drift, _cpu(r))
            pairs.setdefault(key, {}).setdefault(r.model, []).append(r)
    several_cpus = len({_cpu(r) for r in records}) > 1
    lines: list[str] = []
    for (task, preset, optimizer, drift, cpu), by_model in sorted(pairs.items()):
        if not {"ensemble", "epinet"} <= set(by_model):
            continue
        fig = published.get(task)
        target = fig.target if fig is not None else float("inf")
        lines += ["", f"### {task}, {preset} preset, {optimizer}" + (f", {drift}" if drift else "")
                  + (f", on {cpu}" if several_cpus else ""), ""]
        dtypes = {m: ", ".join(f"seed {r.seed} {r.dtype}" for r in by_model[m])
                  for m in ("ensemble", "epinet")}
        lines += [f"Planning dtype: ensemble {dtypes['ensemble']}; epinet {dtypes['epinet']}.", ""]
        rows = [summarise(m, [r.path for r in by_model[m]], target) for m in ("ensemble", "epinet")]
        cols = list(rows[0])
        lines += _table(cols, [[row[c] for c in cols] for row in rows])
        lines += ["", "Per trial (mean over seeds and trials): training seconds and planning ms "
                  "per step.", ""]
        per_trial = [(m, _num(_mean_column(by_model[m], "train_s")),
                      _num(_mean_column(by_model[m], "plan_ms_per_step")))
                     for m in ("ensemble", "epinet")]
        lines += _table(("model", "training s per trial", "planning ms per step"), per_trial)
        lines += [""]
        lines += _table(("model", "measure", *(f"trial {t}" for t in HYBRID_TRIALS)),
                        [(m, label, *(_fmt_small(_mean_at(by_model[m], col, t))
                                      for t in HYBRID_TRIALS))
                         for m in ("ensemble", "epinet")
                         for col, label in (("heldout_nll", "held-out NLL"),
                                            ("epistemic", "epistemic JSD"))])
        # The longest span both models reached; a run short of it is left out of the verdict.
        common = min(max(r.meta.trials for r in by_model[m]) for m in ("ensemble", "epinet"))
        counted = {m: [r for r in by_model[m] if r.meta.trials >= common]
                   for m in ("ensemble", "epinet")}
        short = [f"{m} seed {r.seed} at {r.meta.trials}" for m in ("ensemble", "epinet")
                 for r in by_model[m] if r.meta.trials < common]
        reached = (", which every run here reached," if not short else
                   f" (runs short of them left out: {', '.join(short)} trials)")
        # every counted run reached trial `common`, so each has a best return
        ens = statistics.mean(cast(float, best_within(r, common)) for r in counted["ensemble"])
        epi = statistics.mean(cast(float, best_within(r, common)) for r in counted["epinet"])
        cost = {m: (_mean_column(by_model[m], "plan_ms_per_step"),
                    _mean_column(by_model[m], "train_s")) for m in ("ensemble", "epinet")}
        lines += ["", f"Over the first {common} trials{reached} the epinet "
                  f"is **{verdict(epi, ens)}**{_PREPOSITION[verdict(epi, ens)]} the ensemble "
                  f"(mean best return {epi:.1f} "
                  f"against {ens:.1f}; level means within {100 * LEVEL_SHARE:g}% of the "
                  f"ensemble's absolute value). It plans at "
                  f"{cost['epinet'][0] / cost['ensemble'][0]:.2f}x the ensemble's ms per step and "
                  f"trains at {cost['epinet'][1] / cost['ensemble'][1]:.2f}x its seconds per trial."]
    return lines


def _cpu(record: Record) -> str:
    """The CPU a record ran on, as its ``run.json`` names it."""
    return record.meta.machine.cpu or "unknown CPU"


def _mean_column(records: Sequence[Record], column: str) -> float:
    """Mean of ``column`` over the MPC trials of ``records``."""
    return statistics.mean(float(x) for r in records for x in _column(r, column)[1:])


def _column(record: Record, column: str) -> list[str]:
    with (record.path / TRIALS).open(newline="") as f:
        return [row.get(column) or "nan" for row in csv.DictReader(f)]


def _fmt_small(value: float | None) -> str:
    return DASH if value is None else f"{value:.3g}"


def readme_summary(groups: Sequence[GroupSummary], link: str) -> str:
    """The compact table that goes between the README's markers."""
    lines = _table(("task", "model", "seeds", "trials", "best return mean (min–max)", "published"),
                   [(g.task, f"{g.model} ({g.preset} preset)", str(len(g.seeds)),
                     _span(g.trials, "d"), _best_cell(g), _published_cell(g.published))
                    for g in groups])
    return "\n".join(lines + ["", f"Per run, with commits, machines and the plots: [{link}]({link})."])


def replace_between_markers(text: str, block: str) -> str | None:
    """``text`` with what lies between the results-summary markers replaced by ``block``;
    None when the markers are missing or out of order."""
    start, end = text.find(MARKERS[0]), text.find(MARKERS[1])
    if start < 0 or end < start:
        return None
    head = text[: start + len(MARKERS[0])]
    return f"{head}\n{block}\n{text[end:]}"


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
        block = readme_summary(summary_rows(records, published), _rel(out, readme.parent))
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

