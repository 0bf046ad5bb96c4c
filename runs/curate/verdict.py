"""The report's comparison of the ensemble, PETS's own model, with each other registered model
(the hybrid: the JAX epinet through DLPack) wherever both ran the same experiment, and its
one-line verdict."""
from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import cast

from runs.curate.figures import best_within
from runs.curate.markdown import num, small, table
from runs.curate.records import Published, Record, column_at, trials_column
from runs.drive.summary import summarise

BASELINE = "ensemble"
"""The registered model every other one is compared with: PETS's probabilistic ensemble."""
HYBRID_TRIALS = (1, 5, 10, 25, 50, 100)
"""Trials at which the comparison shows held-out NLL and epistemic JSD."""
LEVEL_SHARE = 0.10
"""A model is "level" when its best return is within this share (of the absolute value) of
the baseline's."""
_PREPOSITION = {"ahead": " of", "level": " with", "behind": ""}
"""How each verdict reads before the baseline's name."""

Experiment = tuple[str, str, str, str, str]
"""(task, preset, optimiser, planner drift, CPU): runs that differ only in model and seed."""


def compared_models() -> tuple[str, ...]:
    """The registered models other than :data:`BASELINE`, in the registry's order."""
    # The registry imports torch; records are read by then (their preset drift needs it too),
    # and the report's modules stay importable without it.
    from runs.launch.models import MODELS
    return tuple(m for m in MODELS if m != BASELINE)


def verdict(best: float, baseline_best: float) -> str:
    """``ahead``, ``level`` or ``behind``: a model's mean best return against the baseline's,
    level within ``LEVEL_SHARE`` of the baseline's absolute value."""
    margin = LEVEL_SHARE * abs(baseline_best)
    if best > baseline_best + margin:
        return "ahead"
    return "level" if best >= baseline_best - margin else "behind"


def comparable_runs(records: Sequence[Record]) -> dict[Experiment, dict[str, list[Record]]]:
    """The plain-PETS runs (TS∞, no bonus) by experiment and model."""
    found: dict[Experiment, dict[str, list[Record]]] = {}
    for r in records:
        if r.bonus == 0 and r.propagation in (None, "tsinf"):
            key = (r.task, r.preset, r.optimizer, r.planner_drift, r.cpu)
            found.setdefault(key, {}).setdefault(r.model, []).append(r)
    return found


def hybrid_section(records: Sequence[Record], published: dict[str, Published]) -> list[str]:
    """Markdown comparing the baseline with each other registered model wherever both were
    recorded with the same task, preset, optimiser and no bonus: ``runs.compare``'s table over
    the records, per-trial costs, held-out NLL and epistemic JSD by trial, and a one-line
    verdict per model: the mean best return within the most trials that both models reached,
    over the runs that reached them. Runs on different CPUs are compared apart (their times
    and float kernels differ), the CPU named in the heading when the records span more than
    one."""
    several_cpus = len({r.cpu for r in records}) > 1
    others = compared_models()
    lines: list[str] = []
    for key, by_model in sorted(comparable_runs(records).items()):
        models = [m for m in others if m in by_model]
        if BASELINE not in by_model or not models:
            continue
        fig = published.get(key[0])
        runs = {m: by_model[m] for m in (BASELINE, *models)}
        lines += _heading(key, several_cpus)
        lines += _comparison(runs, fig.target if fig is not None else float("inf"))
        for model in models:
            lines += ["", _verdict_line(model, runs[BASELINE], runs[model])]
    return lines


def _heading(key: Experiment, several_cpus: bool) -> list[str]:
    task, preset, optimizer, drift, cpu = key
    return ["", f"### {task}, {preset} preset, {optimizer}" + (f", {drift}" if drift else "")
            + (f", on {cpu}" if several_cpus else ""), ""]


def _comparison(runs: dict[str, list[Record]], target: float) -> list[str]:
    """Planning dtypes, ``runs.compare``'s table, per-trial costs and the learning measures of
    the models in ``runs``, the baseline first."""
    dtypes = "; ".join(f"{m} " + ", ".join(f"seed {r.seed} {r.dtype}" for r in rs)
                       for m, rs in runs.items())
    lines = [f"Planning dtype: {dtypes}.", ""]
    rows = [summarise(m, [r.path for r in rs], target) for m, rs in runs.items()]
    cols = list(rows[0])
    lines += table(cols, [[row[c] for c in cols] for row in rows])
    lines += ["", "Per trial (mean over seeds and trials): training seconds and planning ms "
              "per step.", ""]
    lines += table(("model", "training s per trial", "planning ms per step"),
                   [(m, num(mean_column(rs, "train_s")), num(mean_column(rs, "plan_ms_per_step")))
                    for m, rs in runs.items()])
    lines += [""]
    lines += table(("model", "measure", *(f"trial {t}" for t in HYBRID_TRIALS)),
                   [(m, label, *(small(mean_at(rs, col, t)) for t in HYBRID_TRIALS))
                    for m, rs in runs.items()
                    for col, label in (("heldout_nll", "held-out NLL"),
                                       ("epistemic", "epistemic JSD"))])
    return lines


def _verdict_line(model: str, baseline: list[Record], other: list[Record]) -> str:
    """The verdict on ``model`` against the baseline over the longest span both reached; a
    run short of it is left out, and named."""
    runs = {BASELINE: baseline, model: other}
    common = min(max(r.meta.trials for r in rs) for rs in runs.values())
    short = [f"{m} seed {r.seed} at {r.meta.trials}" for m, rs in runs.items()
             for r in rs if r.meta.trials < common]
    reached = (", which every run here reached," if not short else
               f" (runs short of them left out: {', '.join(short)} trials)")
    base, mine = _mean_best_within(baseline, common), _mean_best_within(other, common)
    word = verdict(mine, base)
    plan = mean_column(other, "plan_ms_per_step") / mean_column(baseline, "plan_ms_per_step")
    train = mean_column(other, "train_s") / mean_column(baseline, "train_s")
    return (f"Over the first {common} trials{reached} the {model} is **{word}**"
            f"{_PREPOSITION[word]} the {BASELINE} (mean best return {mine:.1f} against "
            f"{base:.1f}; level means within {100 * LEVEL_SHARE:g}% of the {BASELINE}'s "
            f"absolute value). It plans at {plan:.2f}x the {BASELINE}'s ms per step and trains "
            f"at {train:.2f}x its seconds per trial.")


def _mean_best_within(records: Sequence[Record], trials: int) -> float:
    """Mean best return within ``trials`` over the records that reached it."""
    # every such record has an MPC trial, so a best return
    return statistics.mean(cast(float, best_within(r, trials))
                           for r in records if r.meta.trials >= trials)


def mean_column(records: Sequence[Record], column: str) -> float:
    """Mean of ``column`` over the MPC trials of ``records``."""
    return statistics.mean(float(x) for r in records for x in trials_column(r, column)[1:])


def mean_at(records: Sequence[Record], column: str, trial: int) -> float | None:
    """Mean of ``column`` at ``trial`` over the records that have it."""
    values = [v for r in records if (v := column_at(r, column, trial)) is not None]
    return statistics.mean(values) if values else None
