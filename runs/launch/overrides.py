"""The one set of rules by which a command changes a preset's planner: the launchers' flags
(``--population 400``), ``runs.bench``'s and ``runs.evaluate``'s ``--planner population=400``
all resolve through :func:`override_planner`, so that one override means one planner
everywhere and a combination one command refuses no other accepts."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from pets_torch.mpc import PlannerConfig
from runs.launch.presets import Preset


@dataclass(frozen=True)
class PlannerOverrides:
    """Planner settings that replace a planner's own; ``None`` keeps its value."""

    optimizer: str | None = None
    """``cem`` or ``icem``: the preset's optimiser of that name, applied before the fields
    below; ``None`` keeps the planner's optimiser."""
    noise_beta: float | None = None
    """iCEM's noise exponent β (coloured noise of power spectrum 1/f^β); only with ``icem``,
    since plain CEM samples white noise."""
    init_std_scale: float | None = None
    """Scale of the standard deviation each plan starts from (1: PETS's, a quarter of the
    action range)."""
    population: int | None = None
    """CEM candidates N of the first iteration; the elites keep the optimiser's share of them
    (:attr:`pets_torch.cem.CEMConfig.elite_fraction`)."""
    iterations: int | None = None
    """CEM iterations."""
    particles: int | None = None
    """Particles P per candidate."""
    horizon: int | None = None
    """Plan length H; a replan interval longer than it shrinks to fit."""
    propagation: str | None = None
    """``ts1``, ``tsinf`` or ``expectation``."""
    replan_every: int | None = None
    """Steps between replans; at most the horizon."""


Spell = Callable[[str, object], str]
"""How a command writes one override in its errors: ``("noise_beta", 1.0)`` is ``--noise-beta
1`` on a launcher's command line and ``noise_beta=1`` in ``runs.evaluate --planner``."""


def as_flag(key: str, value: object) -> str:
    """A launcher's spelling (:data:`Spell`): ``--noise-beta 1``."""
    return f"--{key.replace('_', '-')} {value:g}" if isinstance(value, float) else \
        f"--{key.replace('_', '-')} {value}"


def override_planner(planner: PlannerConfig, preset: Preset, o: PlannerOverrides,
                     spell: Spell = as_flag) -> PlannerConfig:
    """``planner`` (a run's, or ``preset.planner``) with the overrides ``o``; ValueError with
    one line, the overrides written by ``spell``, for a combination that cannot plan."""
    cem = planner.cem if o.optimizer is None else preset.optimizer(o.optimizer)
    if o.noise_beta is not None:
        if cem.optimizer != "icem":
            raise ValueError(f"{spell('noise_beta', o.noise_beta)} needs "
                             f"{spell('optimizer', 'icem')} (got {spell('optimizer', cem.optimizer)}"
                             ", which samples white noise)")
        cem = replace(cem, noise_beta=o.noise_beta)
    if o.init_std_scale is not None:
        cem = replace(cem, init_std_scale=o.init_std_scale)
    if o.population is not None:
        cem = replace(cem, population=o.population)
    if o.iterations is not None:
        cem = replace(cem, iterations=o.iterations)
    horizon = o.horizon or planner.horizon
    # PlannerConfig refuses a replan interval longer than the horizon, in one line
    return replace(planner, cem=cem, horizon=horizon,
                   num_particles=o.particles or planner.num_particles,
                   propagation=o.propagation or planner.propagation,
                   # a planner's replan interval shrinks to fit a shorter horizon
                   replan_every=o.replan_every or min(planner.replan_every, horizon))
