"""Hyperparameter presets per task: ``paper`` (Chua et al. 2018, DESIGN.md section 3) and ``fast``
(tuned for a 2-core CPU)."""
from __future__ import annotations

from dataclasses import dataclass, replace

from epinet_jax import EpinetConfig
from pets_torch.cem import CEMConfig
from pets_torch.ensemble import EnsembleConfig
from pets_torch.mpc import PlannerConfig

PRESET_NAMES = ("fast", "paper")


@dataclass(frozen=True)
class Preset:
    """Everything a launcher needs besides the task and the seed."""

    ensemble: EnsembleConfig
    """Model settings for ``--model ensemble``."""
    epinet: EpinetConfig
    """Model settings for ``--model epinet`` (same base network as one ensemble member)."""
    planner: PlannerConfig
    """CEM-MPC settings."""
    trials: int
    """Default number of MPC trials after the random rollout."""


_CARTPOLE_PAPER = Preset(
    ensemble=EnsembleConfig(hidden=(500, 500, 500), weight_decays=(1e-4, 2.5e-4, 2.5e-4, 5e-4)),
    epinet=EpinetConfig(hidden=(500, 500, 500), weight_decays=(1e-4, 2.5e-4, 2.5e-4, 5e-4)),
    planner=PlannerConfig(horizon=25, num_particles=20, cem=CEMConfig(population=400, elites=40)),
    trials=50,
)

# fast: narrower members; 25 epochs per trial, because 5 leave the model far from converged on
# the little data of early trials (seed 0 reached 73 by trial 4 with 5 epochs, 177 with 25);
# an eighth of the paper's candidate x particle rollouts; bfloat16 network passes (AMX).
_CARTPOLE_FAST = Preset(
    ensemble=replace(_CARTPOLE_PAPER.ensemble, hidden=(200, 200, 200), epochs=25,
                     inference_dtype="bfloat16"),
    epinet=replace(_CARTPOLE_PAPER.epinet, hidden=(200, 200, 200), epochs=25),
    planner=PlannerConfig(horizon=25, num_particles=5, cem=CEMConfig(population=200, elites=20)),
    trials=15,
)

PRESETS: dict[str, dict[str, Preset]] = {
    "cartpole": {"paper": _CARTPOLE_PAPER, "fast": _CARTPOLE_FAST},
    "inverted_pendulum": {
        "paper": _CARTPOLE_PAPER,
        "fast": replace(_CARTPOLE_FAST, trials=10),
    },
}


def get_preset(task: str, name: str) -> Preset:
    """The preset ``name`` of ``task``; ValueError naming the allowed values otherwise."""
    if name not in PRESET_NAMES:
        raise ValueError(f"preset '{name}' is not one of {', '.join(PRESET_NAMES)}")
    if task not in PRESETS:
        raise ValueError(f"no presets for task '{task}'; known: {', '.join(PRESETS)}")
    return PRESETS[task][name]
