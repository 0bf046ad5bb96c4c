"""Which optimiser a CEM config is, read from its iCEM fields alone, and how many elites its
population keeps.

Torch-free, so that the tools reading saved ``config.json`` files (records, reports) name a
run's optimiser and count its elites by the same rules as
:attr:`pets_torch.cem.CEMConfig.optimizer` and :attr:`pets_torch.cem.CEMConfig.elites`
without loading torch.
"""
from __future__ import annotations

import math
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


def elite_count(population: int, elite_fraction: float) -> int:
    """The elites K of ``population`` candidates N: ``floor(elite_fraction * N)``, at least one.

    The product is rounded to 9 decimals before the floor, so that a fraction written in
    decimals keeps the count it says: 0.29 of 100 is 29, where the binary product is
    28.999999999999996 (and a share ``K / N`` read back from a count gives K again)."""
    return max(1, math.floor(round(population * elite_fraction, 9)))
