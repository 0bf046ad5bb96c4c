"""The one set of rules by which a command changes a preset's planner: the launchers' flags
(``--population 400``), ``runs.bench``'s and ``runs.evaluate``'s ``--planner population=400``
all resolve through :func:`override_planner`, so that one override means one planner
everywhere and a combination one command refuses no other accepts. An override is a field-path
replacement on the config tree (:data:`PLANNER_PATHS`, :func:`with_paths`): the configs' own
checks then decide what may plan."""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

from pets_torch.mpc import PlannerConfig
from runs.launch.presets import Preset

PLANNER_PATHS: dict[str, str] = {
    "noise_beta": "cem.noise_beta", "init_std_scale": "cem.init_std_scale",
    "population": "cem.population", "iterations": "cem.iterations",
    "particles": "num_particles", "horizon": "horizon", "propagation": "propagation",
    "replan_every": "replan_every",
}
"""Where each planner override goes in :class:`~pets_torch.mpc.PlannerConfig`, as a field path;
``optimizer`` (``cem`` or ``icem``) is the one that is not a field: it takes the preset's
optimiser of that name before the others apply."""


def with_paths(config: Any, values: Mapping[str, Any]) -> Any:
    """Dataclass ``config`` with each dotted field path of ``values`` (``cem.population``)
    replaced, each dataclass of the tree rebuilt once with all its changes, so that its checks
    see the new settings together (a shorter horizon and the replan interval that fits it)."""
    direct: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for path, value in values.items():
        head, _, rest = path.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            direct[head] = value
    for head, inner in nested.items():
        direct[head] = with_paths(getattr(config, head), inner)
    return replace(config, **direct)


Spell = Callable[[str, object], str]
"""How a command writes one override in its errors: ``("noise_beta", 1.0)`` is ``--noise-beta
1`` on a launcher's command line and ``noise_beta=1`` in ``runs.evaluate --planner``."""


def as_flag(key: str, value: object) -> str:
    """A launcher's spelling (:data:`Spell`): ``--noise-beta 1``."""
    return f"--{key.replace('_', '-')} {value:g}" if isinstance(value, float) else \
        f"--{key.replace('_', '-')} {value}"


def override_planner(planner: PlannerConfig, preset: Preset, overrides: Mapping[str, Any],
                     spell: Spell = as_flag) -> PlannerConfig:
    """``planner`` (a run's, or ``preset.planner``) with ``overrides`` (keys ``optimizer`` and
    those of :data:`PLANNER_PATHS`; a None value keeps the planner's); ValueError with one
    line, the overrides written by ``spell``, for a combination that cannot plan. A horizon
    shorter than the planner's replan interval shrinks that interval to fit, unless it is given
    too (then :class:`~pets_torch.mpc.PlannerConfig` refuses one that does not fit)."""
    given = {k: v for k, v in overrides.items() if v is not None}
    unknown = sorted(set(given) - {"optimizer", *PLANNER_PATHS})
    if unknown:
        raise ValueError(f"not a planner override: {', '.join(unknown)}")
    optimizer = given.pop("optimizer", None)
    cem = planner.cem if optimizer is None else preset.optimizer(optimizer)
    if "noise_beta" in given and cem.optimizer != "icem":
        raise ValueError(f"{spell('noise_beta', given['noise_beta'])} needs "
                         f"{spell('optimizer', 'icem')} (got {spell('optimizer', cem.optimizer)}"
                         ", which samples white noise)")
    if "horizon" in given:
        given.setdefault("replan_every", min(planner.replan_every, given["horizon"]))
    return with_paths(replace(planner, cem=cem), {PLANNER_PATHS[k]: v for k, v in given.items()})
