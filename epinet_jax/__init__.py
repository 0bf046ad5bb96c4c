"""epinet_jax: a haiku epinet dynamics model (Osband et al., "Epistemic Neural Networks", 2023).

Pure JAX; never imports torch (``bridge`` connects it to ``pets_torch``).

:class:`EpinetConfig` is imported with the package; everything else needs jax and is loaded on
the first use of any of it, so a program that only builds configs (the launchers' presets, in
an ensemble run) never imports jax. Take those names from the package (``epinet_jax.predict``):
the first use rebinds them all, including ``predict``, which is also the name of a submodule.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from epinet_jax.hyperparameters import EpinetConfig

_JAX_NAMES: dict[str, tuple[str, ...]] = {
    "network": ("Epinet", "EpinetState", "IndexDistribution", "Params", "upgrade_params",
                "with_base_dtype"),
    "predict": ("predict", "predict_base", "predict_many", "predict_with_many"),
    "train": ("FitResult", "fit", "fit_normaliser", "init_opt_state", "loss_fn",
              "make_optimizer", "target_scale", "train_step", "weight_decay"),
}
"""The jax-dependent exports by the submodule defining them."""

if TYPE_CHECKING:  # for type checkers and editors; at run time __getattr__ loads them
    from epinet_jax.network import (
        Epinet,
        EpinetState,
        IndexDistribution,
        Params,
        upgrade_params,
        with_base_dtype,
    )
    from epinet_jax.predict import predict, predict_base, predict_many, predict_with_many
    from epinet_jax.train import (
        FitResult,
        fit,
        fit_normaliser,
        init_opt_state,
        loss_fn,
        make_optimizer,
        target_scale,
        train_step,
        weight_decay,
    )


def __getattr__(name: str) -> Any:
    """Load every jax-dependent export on the first use of one of them."""
    if not any(name in names for names in _JAX_NAMES.values()):
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    for module_name, names in _JAX_NAMES.items():
        module = importlib.import_module(f"{__name__}.{module_name}")
        for export in names:
            # also replaces the package attribute `predict` that importing the submodule set
            globals()[export] = getattr(module, export)
    return globals()[name]


__all__ = ["EpinetConfig", *(name for names in _JAX_NAMES.values() for name in names)]
