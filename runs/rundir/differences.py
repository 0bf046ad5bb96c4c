"""How two runs' ``config.json`` differ, in words and in name tags: what a record's name, a run
directory's name and the report's archive say of a run that is not another's experiment.
Torch-free: records and reports read saved configs without the launchers."""
from __future__ import annotations

from typing import Any

from runs.rundir.config import IGNORED_SETTINGS, upgrade_config

PLANNER_SETTINGS = (("cem", "population", "population"), ("cem", "iterations", "iterations"),
                    (None, "num_particles", "particles"), (None, "horizon", "horizon"),
                    ("cem", "noise_beta", "beta"), ("cem", "population_decay", "decay"),
                    ("cem", "keep_elites", "kept elites"), ("cem", "init_std_scale", "std scale"))
"""Planner settings (section of ``config.json``'s ``planner``, field, label) that make two runs
of one name different experiments: the sizes, and iCEM's settings (a run's name says only
whether it ran iCEM)."""
MODEL_SETTINGS = (("planning_dtype", "dtype", "float32"), ("prior_scale", "prior", None),
                  ("epinet_hidden", "heads", None), ("num_bases", "bases", None),
                  ("logvar_bound_penalty", "bound penalty", None))
"""Model settings (field of ``config.json``'s ``model_config``, label, the value when the field
is absent: runs recorded before it existed ran so; ``None``: a model without the setting) that
also make two runs of one name different experiments: the planning dtype, the epinet's prior
scale, head widths and number of base networks, and the log-variance bound penalty (0.01 in every record made with
free bounds, before they became ``min + softplus(gap)``; 0.002 per network since)."""
NAME_TAGS = {"population": "pop", "iterations": "iters", "particles": "p", "horizon": "h",
             "beta": "beta", "decay": "decay", "kept elites": "keep", "std scale": "std", "dtype": "",
             "prior": "prior", "heads": "heads", "bases": "bases", "bound penalty": "bp"}
"""The short tag of each :data:`PLANNER_SETTINGS` label in a suggested record name."""
OTHER_TAGS = {"trials": "t", "episode_length": "len", "epochs": "ep", "eval_every": "eval",
              "max_train_steps": "steps", "index_spread_weight": "spread",
              "index_spread_in": "spreadin"}
"""The short tag, in a suggested record name, of settings outside :data:`NAME_TAGS` (others:
their name without underscores)."""


def planner_settings(config: dict[str, Any]) -> dict[str, str]:
    """``{label: value}`` of :data:`PLANNER_SETTINGS` in a ``config.json`` (those it holds)
    and, where it has a ``model_config``, of :data:`MODEL_SETTINGS`, the values as text
    (``200``, ``1.3``, ``bfloat16``); an older file's settings under today's names
    (:func:`runs.rundir.upgrade_config`)."""
    return _planner_settings(upgrade_config(config))


def _planner_settings(config: dict[str, Any]) -> dict[str, str]:
    """:func:`planner_settings` of a config already under today's names."""
    planner = config.get("planner") or {}
    found = {}
    for section, key, label in PLANNER_SETTINGS:
        saved = (planner.get("cem") or {}) if section == "cem" else planner
        if key in saved:
            found[label] = f"{saved[key]:g}" if isinstance(saved[key], float) else str(saved[key])
    model = config.get("model_config")
    if isinstance(model, dict):
        for key, label, absent in MODEL_SETTINGS:
            value = model.get(key, absent)
            if isinstance(value, (list, tuple)):
                found[label] = ",".join(str(v) for v in value)
            elif value is not None:
                found[label] = f"{value:g}" if isinstance(value, float) else str(value)
    return found


def setting_changes(old: dict[str, Any], new: dict[str, Any]) -> str:
    """Where two configs' :func:`planner_settings` differ, as ``population 200 -> 400``; empty
    when they agree."""
    a, b = planner_settings(old), planner_settings(new)
    return ", ".join(f"{k} {a.get(k)} -> {b.get(k)}" for k in dict.fromkeys([*a, *b])
                     if a.get(k) != b.get(k))


# The dotted config.json keys that :data:`PLANNER_SETTINGS` and :data:`MODEL_SETTINGS` label.
_LABELLED = {*(f"planner.{'cem.' if section else ''}{key}" for section, key, _ in PLANNER_SETTINGS),
             *(f"model_config.{key}" for key, _, _ in MODEL_SETTINGS)}


_ABSENT = object()
"""The value of a setting one of two configs lacks."""


def _flat(value: Any, key: str = "") -> dict[str, Any]:
    """A ``config.json`` as ``{dotted key: value}``, lists kept whole."""
    if not isinstance(value, dict):
        return {key: value}
    out: dict[str, Any] = {}
    for k, v in value.items():
        out.update(_flat(v, f"{key}.{k}" if key else k))
    return out


def _text(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        return ",".join(_text(v) for v in value)
    return "absent" if value is _ABSENT else str(value)



def other_changes(old: dict[str, Any], new: dict[str, Any]) -> list[tuple[str, Any, Any]]:
    """``(dotted key, old value, new value)`` of every setting where two configs differ beyond
    :func:`setting_changes` (which labels the planner's and model's it knows) and
    :data:`IGNORED_SETTINGS`; a key one of them lacks has the value ``absent``."""
    return _other_changes(upgrade_config(old), upgrade_config(new))


def _other_changes(old: dict[str, Any], new: dict[str, Any]) -> list[tuple[str, Any, Any]]:
    """:func:`other_changes` of two configs already under today's names."""
    a, b = (_flat({k: v for k, v in c.items() if k not in IGNORED_SETTINGS}) for c in (old, new))
    found = []
    for key in dict.fromkeys([*a, *b]):
        x, y = a.get(key, _ABSENT), b.get(key, _ABSENT)
        if key in _LABELLED or x == y:
            continue
        found.append((key, x, y))
    return found


def config_changes(old: dict[str, Any], new: dict[str, Any]) -> str:
    """Every setting where two ``config.json`` differ, but where the run ran
    (:data:`IGNORED_SETTINGS`): the planner's and model's labelled ones
    (:func:`setting_changes`), then the others by name, as ``population 200 -> 400, trials 2
    -> 1``; empty when the two runs are the same experiment."""
    others = [f"{key.rpartition('.')[2]} {_text(x)} -> {_text(y)}"
              for key, x, y in other_changes(old, new)]
    return ", ".join([c for c in (setting_changes(old, new),) if c] + others)


def distinct_name(name: str, config: dict[str, Any], other: dict[str, Any]) -> str:
    """``name`` with ``config``'s settings that differ from ``other``'s put before its seed:
    ``reacher3d-ensemble-tsinf-fast-s0`` at population 400 against 200 gives
    ``reacher3d-ensemble-tsinf-fast-pop400-s0``, at 30 trials against 100
    ``reacher3d-ensemble-tsinf-fast-t30-s0``."""
    config, other = upgrade_config(config), upgrade_config(other)
    mine, theirs = _planner_settings(config), _planner_settings(other)
    tags = "-".join([f"{NAME_TAGS[k]}{v}" for k, v in mine.items() if theirs.get(k) != v]
                    + [f"{OTHER_TAGS.get(leaf, leaf.replace('_', ''))}{_text(value)}"
                       for key, _, value in _other_changes(other, config)
                       if value is not _ABSENT
                       for leaf in (key.rpartition(".")[2],)]).replace("/", "_")
    stem, dash, seed = name.rpartition("-")
    if not tags:
        return name
    return f"{stem}-{tags}-{seed}" if dash and seed.startswith("s") else f"{name}-{tags}"
