"""A run's ``config.json``: reading it under today's names (:func:`upgrade_config`, with the
tables of settings renamed and added since), writing it, and the settings that say where a run
ran rather than what it ran."""
from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from pets_torch.optimizers import elite_count
from runs.rundir.atomic import write_file
from runs.rundir.errors import RunFileError
from runs.rundir.json_files import json_bytes, read_json
from runs.rundir.names import CONFIG

T = TypeVar("T")

IGNORED_SETTINGS = ("device",)
"""Keys of ``config.json`` that say where a run ran, not what it ran: a record is replaced by
a run that differs only in them."""


def read_config(path: Path) -> dict[str, Any]:
    """A run's ``config.json``: a JSON object naming its task and env, in today's names
    (:func:`upgrade_config`)."""
    config = upgrade_config(read_json(path, dict))
    for key in ("task", "env_id"):
        if not isinstance(config.get(key), str):
            raise RunFileError(f"{path}: not a run's config (no \"{key}\")")
    return config


RENAMED_MODEL_SETTINGS = {"inference_dtype": "planning_dtype"}
"""``model_config`` keys of older ``config.json`` files, and today's names of the same settings."""
ADDED_PLANNER_SETTINGS = {"init_std_scale": 1.0}
"""``planner.cem`` keys added since ``config.json`` files were first written, and the value
every run made before had."""

ELITE_FRACTION_BEFORE = 0.1
"""The ``planner.cem.elite_fraction`` of a file from before it existed, when the file held the
count ``elites`` instead: the launchers kept a tenth of the population, at least one, which
this share gives today (:func:`pets_torch.optimizers.elite_count`). A count it does not give
is read as its share of the population, which gives the count back."""

ADDED_PLANNING_SETTINGS = {"bonus_kind": None, "terminal_value": None,
                           "index_spread_weight": 0.0, "index_spread_in": "all"}
"""``planner`` keys added since, and the value every run made before had: the bonus measured
as the epistemic JSD, no terminal value, and the plan scored by its mean over particles."""

ADDED_MODEL_SETTINGS = {"ensemble": {"min_logvar_gap": 0.0},
                        "epinet": {"min_logvar_gap": 0.0, "num_bases": 1}}
"""``model_config`` keys added since, per model, and the value every run made before had."""


def upgrade_config(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` (a ``config.json``'s contents) with the settings an older file names otherwise
    under today's names (:data:`RENAMED_MODEL_SETTINGS`; CEM's elite count as its
    share, :data:`ELITE_FRACTION_BEFORE`), each in its place, and the settings
    added since at the values it ran with (:data:`ADDED_PLANNER_SETTINGS`,
    :data:`ADDED_PLANNING_SETTINGS`, :data:`ADDED_MODEL_SETTINGS`); the argument is
    left as it was. Every reader of a ``config.json`` goes through it, so an old run resumes,
    is reused and is compared as the settings it ran with."""
    planner = config.get("planner")
    if isinstance(planner, dict) and isinstance(planner.get("cem"), dict):
        cem = planner["cem"]
        if any(k not in cem for k in ADDED_PLANNER_SETTINGS):
            cem = {**ADDED_PLANNER_SETTINGS, **cem}
        cem = _elite_fraction(cem)
        if cem is not planner["cem"]:
            config = {**config, "planner": {**planner, "cem": cem}}
    planner = config.get("planner")
    if isinstance(planner, dict) and any(k not in planner for k in ADDED_PLANNING_SETTINGS):
        config = {**config, "planner": {**ADDED_PLANNING_SETTINGS, **planner}}
    model = config.get("model_config")
    if not isinstance(model, dict):
        return config
    added = ADDED_MODEL_SETTINGS.get(str(config.get("model")), {})
    if any(k not in model for k in added):
        model = {**added, **model}
        config = {**config, "model_config": model}
    renames = {old: new for old, new in RENAMED_MODEL_SETTINGS.items()
               if old in model and new not in model}
    if not renames:
        return config
    return {**config, "model_config": {renames.get(k, k): v for k, v in model.items()}}


def _elite_fraction(cem: dict[str, Any]) -> dict[str, Any]:
    """``planner.cem`` with an older file's ``elites`` (a count) as ``elite_fraction`` in its
    place (:data:`ELITE_FRACTION_BEFORE`); ``cem`` itself where there is nothing to rename, or
    where the count or the population is not a positive whole number (left to the checks of
    whoever reads the file)."""
    elites, population = cem.get("elites"), cem.get("population")
    if ("elite_fraction" in cem or not isinstance(elites, int)
            or not isinstance(population, int) or min(elites, population) < 1):
        return cem
    same = elite_count(population, ELITE_FRACTION_BEFORE) == elites
    fraction = ELITE_FRACTION_BEFORE if same else elites / population
    return {("elite_fraction" if k == "elites" else k): (fraction if k == "elites" else v)
            for k, v in cem.items()}


def config_bytes(config: dict[str, Any]) -> bytes:
    """The contents of ``config.json`` holding ``config``."""
    return json_bytes(config, indent=2)


def write_config(run_dir: Path, config: dict[str, Any]) -> None:
    """``config.json``: every resolved setting of the run."""
    write_file(run_dir / CONFIG, config_bytes(config))


def from_saved(cls: type[T], data: Any, key: str = "") -> T:
    """The dataclass ``cls`` a ``config.json`` section ``data`` holds (``key`` its dotted place,
    for errors): nested dataclasses rebuilt by their fields' types, JSON lists as tuples,
    missing keys at the field's default. RunFileError (one line) for a key ``cls`` does not
    have or a section that is not an object: a setting this version cannot run."""
    if not isinstance(data, dict):
        raise RunFileError(f"{CONFIG}: '{key or cls.__name__}' is not an object")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = [k for k in data if k not in names]
    if unknown:
        raise RunFileError(f"{CONFIG}: '{_dotted(key, unknown[0])}' is not a setting of this "
                           f"version's {cls.__name__}")
    return cls(**{k: _saved_value(hints[k], v, _dotted(key, k)) for k, v in data.items()})


def _dotted(key: str, name: str) -> str:
    return f"{key}.{name}" if key else name


def _saved_value(hint: Any, value: Any, key: str) -> Any:
    """``value`` read back as a field of type ``hint``: a dataclass (or None where the type
    allows it), a tuple from a list, anything else as JSON gave it."""
    options = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union,
                                                                   types.UnionType) else (hint,)
    if value is None:
        return None
    for option in options:
        if dataclasses.is_dataclass(option):
            return from_saved(option, value, key)  # type: ignore[arg-type]
        if typing.get_origin(option) is tuple and isinstance(value, list):
            (inner, *_) = typing.get_args(option) or (Any,)
            return tuple(_saved_value(inner, v, key) if isinstance(v, list) else v
                         for v in value)
    return value
