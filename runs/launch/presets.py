"""Hyperparameter presets per task family: ``paper`` (Chua et al. 2018, docs/design.md
section 3.2) and ``fast`` (tuned for a 2-core CPU; each difference and its reason in the same
section's table). A new variant of a family runs with the family's presets; a variant that
needs other values overrides them in :data:`TASK_OVERRIDES`. How each value was measured:
docs/hybrid.md, docs/reproduction.md and docs/benchmarks.md; when it changed: CHANGELOG.md."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from epinet_jax import EpinetConfig  # jax-free: the package loads jax on first use of the rest
from pets_torch.cem import CEMConfig, with_optimizer
from pets_torch.dynamics import DynamicsModel
from pets_torch.ensemble import EnsembleConfig
from pets_torch.loop import Streams
from pets_torch.mpc import PlannerConfig
from pets_torch.precision import planning_dtype
from pets_torch.tasks import TASKS
from pets_torch.tasks.task import Task
from runs.launch.models import MODELS, build_model, model_entry

PRESET_NAMES = ("fast", "paper")

_MODEL_FIELDS = {name: entry.preset_field for name, entry in MODELS.items()}
"""The :class:`Preset` field of each registered model, read from the registry once."""


@dataclass(frozen=True)
class Preset:
    """Everything a launcher needs besides the task and the seed."""

    ensemble: EnsembleConfig
    """Model settings for ``--model ensemble``."""
    epinet: EpinetConfig
    """Model settings for ``--model epinet`` (same base network as one ensemble member)."""
    planner: PlannerConfig
    """CEM-MPC settings; its ``cem`` is the optimiser a run without ``--optimizer`` uses."""
    trials: int
    """Default number of MPC trials after the random rollout."""
    icem: CEMConfig | None = None
    """The optimiser ``--optimizer icem`` uses; ``None``: the planner's CEM with the iCEM
    settings of :func:`pets_torch.cem.with_optimizer`."""
    cem: CEMConfig | None = None
    """The optimiser ``--optimizer cem`` uses where the planner's is iCEM
    (:func:`with_default_optimizer`); ``None``: the planner's as plain CEM."""
    epinets: EpinetConfig | None = None
    """Model settings for ``--model epinets``; ``None``: the epinet's, with as many base
    networks as the ensemble has members unless the epinet's own ``num_bases`` (``--bases``)
    asks for several (:meth:`model_config`)."""

    def optimizer(self, name: str) -> CEMConfig:
        """The CEM config for ``--optimizer name`` (``cem`` or ``icem``)."""
        chosen = {"cem": self.cem, "icem": self.icem}.get(name)
        if chosen is not None:
            return chosen
        return with_optimizer(self.planner.cem, name)

    @property
    def default_optimizer(self) -> str:
        """``cem`` or ``icem``: what the planner's CEM config is."""
        return self.planner.cem.optimizer

    def model_config(self, model: str) -> Any:
        """The config of registered model ``model`` (:data:`runs.launch.models.MODELS`)."""
        if model not in _MODEL_FIELDS:
            model_entry(model)  # the registry's error, naming the models
        return self._field_config(_MODEL_FIELDS[model])

    def model_field(self, model: str) -> str:
        """The field of this preset that holds registered model ``model``'s config."""
        self.model_config(model)  # the registry's error for an unknown model
        return _MODEL_FIELDS[model]

    def _field_config(self, field: str) -> Any:
        config = getattr(self, field)
        if config is None and field == "epinets":
            # derived when asked, so that every change to the epinet (a task's, a flag's)
            # reaches the epinets too
            bases = self.epinet.num_bases
            return replace(self.epinet, num_bases=bases if bases > 1 else self.ensemble.num_members)
        return config

    def map_models(self, change: Callable[[Any], Any]) -> Preset:
        """This preset with ``change(config)`` as every registered model's config (a derived
        one, ``None`` here, follows the config it derives from)."""
        return replace(self, **{f: change(getattr(self, f)) for f in set(_MODEL_FIELDS.values())
                                if getattr(self, f) is not None})


FAST_MAX_TRAIN_STEPS = 2500
"""The fast presets' cap on gradient steps per fit, so a fit's cost stops growing with the
data: it binds from 25 epochs of 3,200 transitions on, and batch 32 x 2,500 steps still gives
the paper's 5 epochs up to 16,000 transitions (docs/benchmarks.md, "Training cost with the
step cap")."""

FAST_ICEM = with_optimizer(CEMConfig(population=100), "icem")
"""The fast presets' iCEM: the peer library's noise, decay and kept elites
(:data:`pets_torch.cem.ICEM_SETTINGS`) on half the fast CEM's population, so that a plan costs
a third of a CEM plan (docs/design.md section 5)."""


_CARTPOLE_PAPER = Preset(
    ensemble=EnsembleConfig(hidden=(500, 500, 500), weight_decays=(1e-4, 2.5e-4, 2.5e-4, 5e-4)),
    epinet=EpinetConfig(hidden=(500, 500, 500), weight_decays=(1e-4, 2.5e-4, 2.5e-4, 5e-4)),
    planner=PlannerConfig(horizon=25, num_particles=20, cem=CEMConfig(population=400)),
    trials=50,
)

# fast, the model for every other family's (_fast): 3 x 200 members for a sixth of the FLOPs
# per pass; 25 epochs, because 5 leave early trials' models unconverged on their little data;
# 200 candidates x 5 particles, an eighth of the paper's rollouts; bfloat16 planning matmuls,
# float32 where the hardware lacks them (on_device). Reasons: docs/design.md section 3.2.
_CARTPOLE_FAST = Preset(
    ensemble=replace(_CARTPOLE_PAPER.ensemble, hidden=(200, 200, 200), epochs=25,
                     planning_dtype="bfloat16", max_train_steps=FAST_MAX_TRAIN_STEPS),
    epinet=replace(_CARTPOLE_PAPER.epinet, hidden=(200, 200, 200), epochs=25,
                   planning_dtype="bfloat16", max_train_steps=FAST_MAX_TRAIN_STEPS),
    planner=PlannerConfig(horizon=25, num_particles=5, cem=CEMConfig(population=200)),
    trials=15,
    icem=FAST_ICEM,
)


def _paper(hidden: tuple[int, ...], decays: tuple[float, ...], lr: float, horizon: int,
           population: int, trials: int) -> Preset:
    """A task's paper preset from the columns of docs/design.md section 3.2's table."""
    return Preset(
        ensemble=EnsembleConfig(hidden=hidden, weight_decays=decays, learning_rate=lr),
        epinet=EpinetConfig(hidden=hidden, weight_decays=decays, learning_rate=lr),
        planner=PlannerConfig(horizon=horizon, num_particles=20,
                              cem=CEMConfig(population=population)),
        trials=trials,
    )


def _fast(paper: Preset, trials: int, horizon: int | None = None) -> Preset:
    """The CPU variant of a paper preset, made the way the cartpole's fast preset is."""
    fast = paper.map_models(lambda c: replace(c, epochs=25, max_train_steps=FAST_MAX_TRAIN_STEPS))
    return replace(
        fast,
        ensemble=replace(fast.ensemble, planning_dtype="bfloat16"),
        epinet=replace(fast.epinet, planning_dtype="bfloat16"),
        planner=PlannerConfig(horizon=horizon or paper.planner.horizon, num_particles=5,
                              cem=CEMConfig(population=200)),
        trials=trials,
        icem=FAST_ICEM,
    )


def with_default_optimizer(preset: Preset, name: str) -> Preset:
    """``preset`` planning with its ``--optimizer name`` config unless told otherwise; the other
    optimiser stays what ``--optimizer`` gives."""
    return replace(preset, planner=replace(preset.planner, cem=preset.optimizer(name)),
                   cem=preset.optimizer("cem"), icem=preset.optimizer("icem"))


def _with_prior(preset: Preset, scale: float) -> Preset:
    """``preset`` with its epinet's prior network scaled by ``scale``."""
    return replace(preset, epinet=replace(preset.epinet, prior_scale=scale))


_REACHER_PAPER = _paper((200,) * 4, (2.5e-4, 5e-4, 5e-4, 5e-4, 7.5e-4), 7.5e-4, 25, 400, 100)
_PUSHER_PAPER = _paper((200,) * 3, (2.5e-4, 5e-4, 5e-4, 7.5e-4), 1e-3, 25, 500, 100)
# The pusher's epinet: prior 1 and (50, 50) heads, the settings whose epistemic spread and
# held-out joint NLL come closest to the ensemble's; the mean's error hardly depends on them,
# and a smaller prior leaves the indices nearly agreeing off the data (docs/reproduction.md, "The
# epinet's settings by model quality"; the earlier 0.1 in CHANGELOG.md).
_PUSHER_FAST = _fast(_PUSHER_PAPER, 30)
_PUSHER_FAST = replace(_PUSHER_FAST, epinet=replace(_PUSHER_FAST.epinet, prior_scale=1.0,
                                                    epinet_hidden=(50, 50)))
_CHEETAH_PAPER = _paper((200,) * 4, (2.5e-5, 5e-5, 7.5e-5, 7.5e-5, 1e-4), 1e-3, 30, 500, 300)
# Halfcheetah's epinet keeps prior 0.1: there it already spreads as much as the ensemble,
# while a prior of 1 is more than a 15 x 15 epinet can cancel within the step cap, so its mean
# is far off and its first trials do not learn to run (docs/reproduction.md, "The epinet's prior on
# halfcheetah" and "Halfcheetah: the same scores"). Reacher3d fits as well at 1 and keeps it.
_CHEETAH_FAST = _with_prior(_fast(_CHEETAH_PAPER, 20), 0.1)
# Mountain car has no paper column; its model is the cartpole's small one and its horizon the
# paper's default. Plain PETS rarely reaches the goal, which makes it the test bed of the
# epistemic reward.
_MOUNTAIN_PAPER = replace(_CARTPOLE_PAPER, trials=30)
# fast: the dynamics are 2-D and smooth, so 3 x 64 members fit them; the 999-step episodes make
# the planner's cost per step the budget, hence half the cartpole's population and a replan
# every 5 steps, in which the car moves little (the epistemic bonus makes a plan 3-5x dearer);
# it plans in float32, the configs' default, as bfloat16 was not measured on it.
_MOUNTAIN_FAST = Preset(
    ensemble=replace(_CARTPOLE_PAPER.ensemble, hidden=(64, 64, 64), epochs=25,
                     max_train_steps=FAST_MAX_TRAIN_STEPS),
    epinet=replace(_CARTPOLE_PAPER.epinet, hidden=(64, 64, 64), epochs=25,
                   max_train_steps=FAST_MAX_TRAIN_STEPS),
    planner=PlannerConfig(horizon=30, num_particles=5, cem=CEMConfig(population=100),
                          replan_every=5),
    trials=15,
)

# Fast cartpole plans with iCEM: at half CEM's population, beta 2 and half PETS's initial std
# (the best of the exact-rollout planners), both models passed 170 within 5 trials on seeds
# 0-2, as with CEM, at about a quarter of CEM's planning time (docs/benchmarks.md, "iCEM with
# learned models"). `--optimizer cem` gives the CEM above; the variants (inverted_pendulum)
# follow the family.
_CARTPOLE_FAST = with_default_optimizer(
    replace(_CARTPOLE_FAST, icem=replace(FAST_ICEM, init_std_scale=0.5)), "icem")

PRESETS: dict[str, dict[str, Preset]] = {
    "cartpole": {"paper": _CARTPOLE_PAPER, "fast": _CARTPOLE_FAST},
    "reacher": {"paper": _REACHER_PAPER, "fast": _fast(_REACHER_PAPER, 30)},
    "pusher": {"paper": _PUSHER_PAPER, "fast": _PUSHER_FAST},
    "halfcheetah": {"paper": _CHEETAH_PAPER, "fast": _CHEETAH_FAST},
    "mountain_car": {"paper": _MOUNTAIN_PAPER, "fast": _MOUNTAIN_FAST},
}
"""Presets by task family (:attr:`pets_torch.tasks.TaskEntry.family`) and name."""

_REACHER_FAST = PRESETS["reacher"]["fast"]
# reacher3d plans with the paper's 400 candidates: at 200 the planner, not the model, held the
# returns back, and more particles did not help (docs/reproduction.md, "Reacher3d: the fast
# preset's population, not the model").
_REACHER3D_FAST_PLANNER = replace(
    _REACHER_FAST.planner, cem=replace(_REACHER_FAST.planner.cem, population=400))
# ... and since iCEM was measured on it, reacher3d plans with iCEM: half PETS's initial std and
# beta 1 (the exact-rollout planners' best there), at about 330 samples per plan against
# CEM's 2,000; on seed 0 its best of 30 trials beat CEM's (docs/benchmarks.md, "iCEM with learned
# models"). `--optimizer cem` gives the 400-candidate CEM above.
_REACHER3D_ICEM = replace(FAST_ICEM, noise_beta=1.0, init_std_scale=0.5)

TASK_OVERRIDES: dict[str, dict[str, dict[str, Any]]] = {
    # Balancing from upright is learnt in fewer trials than the swing-up.
    "inverted_pendulum": {"fast": {"trials": 10}},
    "reacher3d": {"fast": {"planner": replace(_REACHER3D_FAST_PLANNER, cem=_REACHER3D_ICEM),
                           "cem": _REACHER3D_FAST_PLANNER.cem, "icem": _REACHER3D_ICEM}},
}
"""Preset fields a task variant sets differently from its family: task -> preset -> values."""


def get_preset(task: str, name: str) -> Preset:
    """The preset ``name`` of ``task``'s family with the task's overrides; ValueError naming the
    allowed values otherwise."""
    if name not in PRESET_NAMES:
        raise ValueError(f"preset '{name}' is not one of {', '.join(PRESET_NAMES)}")
    if task not in TASKS:
        raise ValueError(f"no presets for task '{task}'; known: {', '.join(TASKS)}")
    family = TASKS[task].family
    if family not in PRESETS:
        raise ValueError(f"no presets for task family '{family}'; known: {', '.join(PRESETS)}")
    return replace(PRESETS[family][name], **TASK_OVERRIDES.get(task, {}).get(name, {}))


def on_device(preset: Preset, device: str) -> Preset:
    """``preset`` as ``--dtype auto`` plans with it on ``device``: a bfloat16 planning dtype
    becomes float32 where the device has no bfloat16 matmuls in hardware
    (:func:`pets_torch.precision.planning_dtype`)."""
    return preset.map_models(
        lambda config: replace(config, planning_dtype=planning_dtype(config.planning_dtype, device)))


def derived_width(obs_dim: int, act_dim: int) -> int:
    """The hidden width of a derived preset's fast networks: 16 units per model input
    (observation plus action), at least 64 and at most the fast presets' 200."""
    return min(200, max(64, 16 * (obs_dim + act_dim)))


def derived_preset(obs_dim: int, act_dim: int, name: str) -> tuple[Preset, str]:
    """The preset ``name`` of a task nobody tuned (a custom env), derived from its sizes, and
    one line saying how (``config.json``'s ``preset_source``).

    ``fast``: the cartpole fast preset (its CEM planner, epochs, step cap, planning dtype and
    iCEM) with three hidden layers of :func:`derived_width`, planning with CEM unless told
    otherwise, as iCEM's settings were confirmed on the tuned tasks only; ``paper``: the
    cartpole paper preset as it is (3 x 500), the PETS paper's smallest task."""
    get_preset("cartpole", name)  # the same error for an unknown preset name
    if name == "paper":
        return _CARTPOLE_PAPER, "derived: the cartpole paper preset unchanged (3 x 500)"
    width = derived_width(obs_dim, act_dim)
    hidden = (width,) * 3
    preset = with_default_optimizer(_CARTPOLE_FAST, "cem").map_models(
        lambda config: replace(config, hidden=hidden))
    return preset, (f"derived from sizes (obs {obs_dim}, act {act_dim}): the cartpole fast "
                    f"preset with 3 x {width} hidden (16 per input, 64 to 200)")


def make_model(name: str, task: Task, preset: Preset, streams: Streams, device: str) -> DynamicsModel:
    """The dynamics model ``name`` sized for ``task``, with its config from ``preset``."""
    return build_model(name, task, preset.model_config(name), streams, device)
