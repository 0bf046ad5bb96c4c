"""Names of runs, from their settings; torch-free, so the record and report tools use them too."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pets_torch.optimizers import PLAIN_CEM, optimizer_name


def optimizer_of(cem: Mapping[str, Any]) -> str:
    """The optimiser of a saved CEM config (``config.json``'s ``planner.cem``), by the rule of
    :attr:`pets_torch.cem.CEMConfig.optimizer`; a field it lacks has its plain-CEM value."""
    return optimizer_name(**{k: cem.get(k, plain) for k, plain in PLAIN_CEM.items()})


def run_name(task: str, model: str, propagation: str, optimizer: str, bonus: float, preset: str,
             seed: int, value: bool = False) -> str:
    """``<task>-<model>-<propagation>[-icem][-bonusB]-<preset>[-value]-s<seed>``: a run
    directory's name, and its record's; ``value``: the planner adds a terminal value
    (``--terminal-value``)."""
    opt = "" if optimizer == "cem" else f"-{optimizer}"
    extra = f"-bonus{bonus:g}" if bonus else ""
    return f"{task}-{model}-{propagation}{opt}{extra}-{preset}{'-value' if value else ''}-s{seed}"


def config_run_name(config: Mapping[str, Any]) -> str:
    """:func:`run_name` of a saved ``config.json``."""
    planner = config.get("planner") or {}
    return run_name(config["task"], config["model"], planner.get("propagation", "tsinf"),
                    optimizer_of(planner.get("cem") or {}),
                    float(planner.get("epistemic_bonus") or 0.0), config["preset"],
                    int(config["seed"]), value=planner.get("terminal_value") is not None)
