"""Today's preset as a ``config.json``: what a record is measured against, for its name and
for the headline."""
from __future__ import annotations

import copy
import functools
from typing import Any

ASIDE = ("device", "trials", "model_config.planning_dtype")
"""``config.json`` keys in which a run may differ from today's preset and still be a run of it:
where it ran, how many trials it was asked for (the headline asks that it ran its own), and the
planning dtype that ``--dtype auto`` picks by CPU (the tables name each record's dtype)."""


@functools.cache
def _todays(task: str, model: str, seed: int, flags: tuple[str, ...]) -> dict[str, Any] | None:
    # the launchers import torch: only when a record is named or a report written
    from pets_torch.tasks import TASKS
    from runs.launch.launchers import LAUNCHERS
    from runs.launch.settings import resolve

    if task not in TASKS:
        return None
    argv = ["--env", task, "--model", model, "--seed", str(seed), *flags]
    try:
        return resolve(LAUNCHERS[TASKS[task].family], argv).config()
    except SystemExit:  # a model this task cannot run
        return None


def todays_config(task: str, model: str, seed: int, flags: tuple[str, ...] = ()
                  ) -> dict[str, Any] | None:
    """``config.json`` of ``python -m runs.<family> --env task --model model --seed seed
    FLAGS`` as the launchers resolve it today, less :data:`ASIDE`; None for a task or model
    they do not run (a custom env's) or flags they refuse."""
    found = _todays(task, model, seed, flags)
    return None if found is None else without_aside(found)


def named_flags(config: dict[str, Any]) -> tuple[str, ...]:
    """The flags that give a run the parts of its name beyond task, model, preset and seed
    (:func:`runs.launch.run_names.run_name`): its optimiser, propagation, bonus and terminal
    value (whose own settings then count against ``--terminal-value``'s defaults)."""
    from runs.launch.run_names import optimizer_of

    planner = config.get("planner") or {}
    flags = ["--optimizer", optimizer_of(planner.get("cem") or {})]
    if planner.get("propagation"):
        flags += ["--propagation", str(planner["propagation"])]
    if planner.get("epistemic_bonus"):
        flags += ["--epistemic-bonus", f"{planner['epistemic_bonus']:g}"]
    if planner.get("terminal_value") is not None:
        flags.append("--terminal-value")
    return tuple(flags)


def without_aside(config: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``config`` without the keys of :data:`ASIDE`."""
    out = copy.deepcopy(config)
    for key in ASIDE:
        *parents, leaf = key.split(".")
        node: Any = out
        for p in parents:
            node = node.get(p) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(leaf, None)
    return out
