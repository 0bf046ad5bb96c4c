"""Which optimiser a CEM config is, read from its iCEM fields alone, and how many elites a
population keeps.

Torch-free, so that the tools reading saved ``config.json`` files (records, reports) name a
run's optimiser by the same rule as :attr:`pets_torch.cem.CEMConfig.optimizer` without loading
torch.
"""
from __future__ import annotations

from typing import Any

OPTIMIZERS = ("cem", "icem")
"""The optimisers ``--optimizer`` chooses from."""

PLAIN_CEM: dict[str, Any] = {"noise_beta": 0.0, "population_decay": 1.0, "keep_elites": 0.0,
                             "execute_best": False}
"""The iCEM fields' values that make iCEM the PETS paper's CEM (white noise, no population
decay, no kept elites, the mean executed)."""


def optimizer_name(noise_beta: float, population_decay: float, keep_elites: float,
                   execute_best: bool) -> str:
    """``cem`` when every iCEM field has its :data:`PLAIN_CEM` value, else ``icem``."""
    given = {"noise_beta": noise_beta, "population_decay": population_decay,
             "keep_elites": keep_elites, "execute_best": bool(execute_best)}
    return "cem" if given == PLAIN_CEM else "icem"


POPULATION_PER_ELITE = 10
"""CEM candidates per elite in every preset (the paper's 400 and 40); a population set on the
command line keeps the share (:func:`elites_for`)."""


def elites_for(population: int) -> int:
    """The elites of a CEM population of ``population`` candidates, at least one."""
    return max(1, population // POPULATION_PER_ELITE)
