"""Which records are the project's answer: the headline pools, per task and model, only the
records of full-length runs at today's preset, one per seed; every other record is listed apart
in the report's archive, with the reason, and can never move a headline number."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from runs.curate.records import Record
from runs.curate.today import todays_config, without_aside
from runs.rundir.differences import config_changes

HEADLINE_TRIALS = {"cartpole": 15, "pusher": 100, "reacher3d": 30, "halfcheetah": 30}
"""The trial count each task's headline is read at: the published figure's for cartpole (15)
and pusher (100); 30 for reacher3d (published at 100) and halfcheetah (a port's 116), the most
that three seeds of both models afford on a 2-core CPU. A headline record has run at least this
many MPC trials, and its statistics use trials 1 to this count only."""
HEADLINE_MODELS = ("ensemble", "epinet")
"""The models the headline compares: PETS's ensemble and the JAX epinet behind the planner."""


def preset_changes(record: Record) -> str | None:
    """How ``record``'s settings differ from today's preset of its task, model and seed
    (``population 200 -> 400``), but for :data:`runs.curate.today.ASIDE`; empty when they
    agree, None when the launchers have no preset for it today."""
    today = todays_config(record.task, record.model, record.seed)
    if today is None:
        return None
    return config_changes(today, without_aside(record.config))


@dataclass(frozen=True)
class Selection:
    """The records split into the headline and the archive."""

    rows: dict[tuple[str, str], tuple[Record, ...]]
    """``(task, model)``: the headline records, one per seed, by seed; every headline task has
    both models' keys (empty where no record qualifies)."""
    archive: tuple[tuple[Record, str], ...]
    """Every other record, with why it is not in the headline."""


def select(records: Sequence[Record]) -> Selection:
    """Split ``records`` into :class:`Selection`: a record joins its task and model's headline
    row when the task has a :data:`HEADLINE_TRIALS` count that it ran, its model is one of
    :data:`HEADLINE_MODELS` and its settings are today's preset's; of two records of one seed
    the one recorded first stays, so that a later record of a seed changes nothing."""
    rows: dict[tuple[str, str], dict[int, Record]] = {
        (t, m): {} for t in sorted({r.task for r in records} & set(HEADLINE_TRIALS))
        for m in HEADLINE_MODELS}
    archive: list[tuple[Record, str]] = []
    for r in sorted(records, key=lambda r: (r.meta.date, r.name)):
        reason = _not_headline(r)
        if not reason:
            kept = rows[r.task, r.model].get(r.seed)
            if kept is None:
                rows[r.task, r.model][r.seed] = r
                continue
            reason = f"a second record of seed {r.seed} (the headline keeps {kept.name})"
        archive.append((r, reason))
    archive.sort(key=lambda ra: (ra[0].task, ra[0].label, ra[0].seed, ra[0].name))
    return Selection({k: tuple(v[s] for s in sorted(v)) for k, v in rows.items()},
                     tuple(archive))


def _not_headline(r: Record) -> str:
    """Why ``r`` is not a headline record; empty when it is one."""
    trials = HEADLINE_TRIALS.get(r.task)
    if trials is None:
        return "no headline for this task"
    if r.model not in HEADLINE_MODELS:
        return f"model {r.model} is not one the headline compares"
    changes = preset_changes(r)
    if changes is None:
        return "no preset for it today"
    if changes:
        return f"settings other than today's preset: {changes}"
    if r.meta.trials < trials:
        return f"{r.meta.trials} of the headline's {trials} trials"
    return ""
