"""The records ``python -m runs.record`` keeps under ``docs/results``, read back as
:class:`Record` objects, and the published figures they are checked against."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from runs.launch.run_names import optimizer_of
from runs.rundir.config import upgrade_config
from runs.rundir.differences import planner_settings
from runs.rundir.errors import RunFileError
from runs.rundir.json_files import jsonable, read_json
from runs.rundir.names import CONFIG, RECORDS, RUN_JSON, TRIALS
from runs.rundir.published import PUBLISHED, published_figures
from runs.rundir.trials import read_trials

DEFAULT_DEST = RECORDS
"""Where ``runs.record`` writes records and ``runs.report`` reads them."""


class RecordError(ValueError):
    """A run directory (or record) that cannot be read; the message is one line."""


@dataclass(frozen=True)
class Machine:
    """Where the record was made (run ``runs.record`` on the machine that made the run)."""

    cpu: str | None
    cores: int
    """Cores this process may use (its CPU affinity), not the machine's total."""
    gpu: str | None


@dataclass(frozen=True)
class RunMeta:
    """What ``run.json`` holds."""

    run: str
    task: str
    source: str
    """The run directory recorded, without the folders of the machine that made it
    (:func:`source_of`): relative to the repository root when the run lies inside it
    (``results/repro/cartpole-ensemble-tsinf-fast-s0``), else from its last ``results``
    folder on, else the run directory's name."""
    commit: str | None
    """The code that ran the run, from its ``code.json`` (written by the launcher at the start);
    for a run without one, the recording checkout's HEAD."""
    dirty: bool | None
    """Uncommitted changes in that code (outside the records)."""
    date: str
    """When recorded, UTC ISO 8601."""
    last_trial_at: str
    """When ``trials.csv`` was last written (the last finished trial), UTC ISO 8601."""
    machine: Machine
    torch_threads: int | None
    torch_threads_note: str
    wall_s: float
    """``wall_s`` of the last finished trial (a resumed run's excludes the pause)."""
    trials: int
    """MPC trials finished (trial 0, the random rollout, not counted)."""
    resumed: bool
    restarted: bool
    learning_curve: str
    """``copied``, or ``redrawn`` from trials.csv when the run's plot was missing or older."""
    resumed_with: tuple[str, ...] = ()
    """Commits other than ``commit`` that continued the run after a ``--resume``."""
    planning_dtype_changes: tuple[str, ...] = ()
    """``float32 after trial 11``: a ``--resume --dtype`` that planned the later trials in
    another dtype than ``config.json``'s first trials (which then says the last one)."""
    cpu_changes: tuple[str, ...] = ()
    """``AMD EPYC (family 25 model 1, AVX2) after trial 11``: a resume on another CPU kind than
    the one before it (``machine`` is where the record was made)."""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RunMeta:
        return cls(**{**data, "machine": Machine(**data["machine"]),
                      "resumed_with": tuple(data.get("resumed_with", ())),
                      "planning_dtype_changes": tuple(data.get("planning_dtype_changes", ())),
                      "cpu_changes": tuple(data.get("cpu_changes", ()))})



@dataclass(frozen=True)
class Published:
    """A published PETS figure: best-so-far return within ``trials`` (read off a plot)."""

    ret: float
    trials: int
    tolerance: float
    """How far below ``ret`` a reproduction may land and still count."""
    source: str
    precision: float = 0.0
    """How exactly ``ret`` was read (± this many return units): a verdict against the figure
    widens its interval by this much on both sides."""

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
    """The model's planning dtype (``float32`` for records from before it was a setting), or
    from which trial on, for a run whose resumes changed it (``float32 after trial 11``)."""
    config: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    """The record's ``config.json``, under today's names (:func:`runs.rundir.upgrade_config`)."""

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
        planner = self.config.get("planner") or {}
        if self.bonus:
            # the bonus's measure, where it is not the epistemic JSD: another experiment
            kind = planner.get("bonus_kind")
            parts.append(f"β={self.bonus:g}" + (f" on the {kind}" if kind else ""))
        if planner.get("terminal_value"):
            parts.append("terminal value")
        if self.drift:
            parts.append(self.drift)
        return ", ".join(parts)

    @property
    def cpu(self) -> str:
        """The CPU the run ran on, as its ``run.json`` names it."""
        return self.meta.machine.cpu or "unknown CPU"


def load_published(path: Path = PUBLISHED) -> dict[str, Published]:
    """The published figures by task."""
    return {task: Published(float(v["return"]), int(v["trials"]), float(v["tolerance"]),
                            str(v.get("source", "")), float(v.get("precision", 0.0)))
            for task, v in published_figures(path).items()}


def preset_drift(config: dict) -> str:
    """The planner settings (:data:`runs.rundir.differences.PLANNER_SETTINGS`, and the model's planning
    dtype) in which a record's ``config.json`` differs from today's preset of the same name
    and optimiser, as ``population 200, particles 10``; empty when they agree (or the
    task has no preset today). Command-line overrides count as differences too: the tables
    keep such runs apart from the preset's."""
    # Both import torch: only when records are read, so the report's modules import without it.
    from runs.launch.models import MODELS
    from runs.launch.presets import get_preset
    planner = config.get("planner") or {}
    try:
        preset = get_preset(config["task"], config["preset"])
    except (KeyError, ValueError):
        return ""
    today = {"planner": {**jsonable(preset.planner),
                         "cem": jsonable(preset.optimizer(optimizer_of(planner.get("cem") or {})))}}
    if config.get("model") in MODELS:
        today["model_config"] = jsonable(preset.model_config(config["model"]))
    now = planner_settings(today)
    diffs = [f"{label} {value}" for label, value in planner_settings(config).items()
             if value != now.get(label)]
    from pets_torch.tasks import TASKS

    length = config.get("episode_length")
    if config["task"] in TASKS and length is not None and (
            int(length) != TASKS[config["task"]].factory().episode_length):
        diffs.append(f"episode length {length}")  # its returns are over other episodes
    return ", ".join(diffs)


def load_record(path: Path) -> Record:
    """The record in ``path``; ``RecordError`` (one line naming the file where one is at fault)
    if a file is missing or unreadable."""
    try:  # read as data: records are committed by anyone
        config, data = upgrade_config(read_json(path / CONFIG)), read_json(path / RUN_JSON)
    except RunFileError as err:
        raise RecordError(str(err)) from None
    try:
        meta = RunMeta.from_json(data)
    except (KeyError, TypeError, ValueError) as err:
        raise RecordError(f"{path / RUN_JSON}: not a run record ({type(err).__name__}: "
                          f"{err})") from None
    try:
        rows = read_trials(path / TRIALS)
    except RunFileError as err:
        raise RecordError(str(err)) from None
    if not rows or int(rows[-1]["trial"]) != meta.trials:
        held = f"trials 0-{rows[-1]['trial']}" if rows else "no trial"
        raise RecordError(f"{path / TRIALS}: holds {held}, but {RUN_JSON} says "
                          f"{meta.trials} MPC trials")
    try:
        planner = config.get("planner") or {}
        return Record(
            path=path, task=config["task"], model=config["model"], preset=config["preset"],
            seed=int(config["seed"]), propagation=planner.get("propagation"),
            bonus=float(planner.get("epistemic_bonus") or 0.0),
            optimizer=optimizer_of(planner.get("cem") or {}),
            trials_planned=config.get("trials"),
            trial=tuple(int(r["trial"]) for r in rows),
            returns=tuple(float(r["return"]) for r in rows), meta=meta,
            drift=_with_dtype_changes(preset_drift(config), meta.planning_dtype_changes),
            dtype=", then ".join(meta.planning_dtype_changes) or str(
                (config.get("model_config") or {}).get("planning_dtype", "float32")),
            config=config,
        )
    except (OSError, KeyError, TypeError, ValueError) as err:
        raise RecordError(f"{path}: not a readable record ({type(err).__name__}: {err})") from None


def _with_dtype_changes(drift: str, changes: Sequence[str]) -> str:
    """``drift`` whose planning dtype, the last of a run whose resumes changed it, says from
    when (``dtype float32 after trial 11``); a run whose first trials planned as the preset
    does gets the part added."""
    if not changes:
        return drift
    parts = [d for d in drift.split(", ") if d and not d.startswith("dtype ")]
    return ", ".join([*parts, "dtype " + ", then ".join(changes)])


def load_records(root: Path = DEFAULT_DEST) -> list[Record]:
    """Every record under ``root/<task>/<run>/``, by task, model, preset, seed and name."""
    if not root.is_dir():
        raise RecordError(f"{root}: no such directory of records")
    records = [load_record(run) for task in sorted(root.iterdir()) if task.is_dir()
               for run in sorted(task.iterdir())
               if run.is_dir() and not run.name.startswith(".")]  # ".x.tmp": a record being made
    check_distinct_seeds(records)
    return sorted(records, key=lambda r: (r.task, r.label, r.preset, r.seed, r.name))


def check_distinct_seeds(records: Sequence[Record]) -> None:
    """``RecordError`` naming both records where two of one task with different seeds hold
    the same returns (one's sequence equal to, or the start of, the other's): a trial log
    copied under another seed's name, which would count one run twice. Different seeds draw
    different random-action rollouts, so their trial-0 returns already differ."""
    by_task: dict[str, list[Record]] = {}
    for r in records:
        by_task.setdefault(r.task, []).append(r)
    for runs in by_task.values():
        for i, a in enumerate(runs):
            for b in runs[i + 1:]:
                n = min(len(a.returns), len(b.returns))
                if a.seed != b.seed and n >= 1 and a.returns[:n] == b.returns[:n]:
                    raise RecordError(
                        f"{b.path / TRIALS}: its returns are those of {a.path / TRIALS} "
                        f"(seed {a.seed}), but it says seed {b.seed}")


def trials_column(record: Record, column: str) -> list[str]:
    """``column`` of the record's ``trials.csv``, one cell per trial, ``nan`` where empty."""
    return [row.get(column) or "nan" for row in read_trials(record.path / TRIALS)]


def column_at(record: Record, column: str, trial: int) -> float | None:
    """``column`` of the record's ``trials.csv`` at ``trial``; None where empty or not run."""
    for row in read_trials(record.path / TRIALS):
        if int(row["trial"]) == trial and row.get(column):
            return float(row[column])
    return None
