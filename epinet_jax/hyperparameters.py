"""Hyperparameters of the epinet dynamics model and its training."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class EpinetConfig:
    """Architecture and training settings; frozen so a network spec can be a jit static argument."""

    hidden: tuple[int, ...] = (200, 200, 200)
    """Hidden layer sizes of the base Gaussian MLP (swish activations)."""
    index_dim: int = 8
    """Dimension ``d`` of the epistemic index ``z ~ N(0, I_d)``."""
    epinet_hidden: tuple[int, ...] = (15, 15)
    """Hidden layer sizes of the learnable epinet and of its fixed prior (relu activations)."""
    prior_scale: float = 1.0
    """Multiplier of the fixed prior network's output; sets the epistemic spread off the data."""
    prior_sees_index: bool = False
    """Whether the prior's hidden layers also take ``z`` (``mlp_P([f, z])^T z``, the learnable
    net's form) instead of only the final dot product (``mlp_P(f)^T z``, an ensemble of ``d``
    random heads on shared hidden units). The learnable net cannot cancel a prior that is
    nonlinear in ``z`` inside the data, and the leftover spread leaks into the variance: on the
    1-D sine test of tests/test_epinet_jax.py (noise variance 0.01) True gave in-data epistemic
    std 0.17, out/in ratio 3.6, predicted variance 0.065; False gave 0.021, 31 and 0.0108."""
    zero_init_epinet: bool = False
    """Start the learnable epinet's output layer at zero, so that at initialisation the index
    term is the prior alone (a random learnable head adds its own spread, which training on the
    data shrinks only where the data are)."""
    num_index_samples: int = 8
    """Index samples ``z`` per training batch; the loss is averaged over them."""
    learning_rate: float = 1e-3
    """Adam step size."""
    weight_decays: tuple[float, ...] = (1e-4, 2.5e-4, 2.5e-4, 5e-4)
    """L2 coefficient ``wd * sum(W^2) / 2`` per base layer, last entry = output layer.
    Must have ``len(hidden) + 1`` entries."""
    epinet_weight_decay: float = 1e-4
    """L2 coefficient on the learnable epinet's weights (the prior is never decayed)."""
    epochs: int = 5
    """Passes over the data per ``fit`` call (an upper bound when early stopping is on)."""
    batch_size: int = 32
    """Rows per optimiser step."""
    holdout_fraction: float = 0.0
    """Fraction of each ``fit`` call's data held out for early stopping; 0 disables holdout."""
    patience: int = 5
    """Epochs without holdout improvement before stopping (only used with holdout)."""
    max_train_steps: int | None = None
    """Cap on the optimiser steps of one ``fit`` call; ``None`` runs all ``epochs``. Without it
    a fit costs epochs x data and grows every trial."""
    logvar_bound_penalty: float = 0.002
    """Coefficient of ``sum(max_logvar) - sum(min_logvar)`` in the loss of this one network:
    PETS adds 0.01 to the sum of its 5 members' NLLs, 0.002 per network, which is what the
    ensemble's per-network coefficient also defaults to."""
    planning_dtype: str = "float32"
    """Dtype of the base network's matmuls when planning: ``bfloat16`` multiplies bfloat16
    copies of the base weights (cast once per fit) and bfloat16 activations with float32
    accumulation; biases, swish, the log-variance head, the epinet and its prior stay float32,
    and training is float32 either way."""
    max_logvar_init: float = 0.5
    """Initial value of the learnable soft upper bound on the log-variance."""
    min_logvar_init: float = -10.0
    """Initial value of the learnable soft lower bound on the log-variance."""
    min_logvar_gap: float = 0.0
    """Least distance kept between the bounds, ``max = min + min_logvar_gap + softplus(gap)``:
    with 0 the bound penalty can close the gap on an output until its log-variance is one
    constant for every input (docs/reproduction.md, "What the joint-NLL gap is made of")."""

    num_bases: int = 1
    """Independent epinets, each its own base network, epinet and prior, fitted on its own
    bootstrap of the data and mixed as an ensemble (index ``(base, z)``,
    ``bridge.EpinetEnsemble``); 1 is the one epinet. Costs ``num_bases`` times its training
    and planning."""

    def __post_init__(self) -> None:
        if len(self.weight_decays) != len(self.hidden) + 1:
            raise ValueError(
                f"weight_decays needs len(hidden) + 1 = {len(self.hidden) + 1} entries "
                f"(one per base layer, last = output), got {len(self.weight_decays)}"
            )
        if not 0.0 <= self.holdout_fraction < 1.0:
            raise ValueError(f"holdout_fraction must be in [0, 1), got {self.holdout_fraction}")
        if self.max_train_steps is not None and self.max_train_steps < 1:
            raise ValueError(f"max_train_steps={self.max_train_steps} must be >= 1 or None")
        if self.planning_dtype not in ("float32", "bfloat16"):
            raise ValueError(f"planning_dtype '{self.planning_dtype}' is not one of float32, bfloat16")
        if not 0.0 <= self.min_logvar_gap < self.max_logvar_init - self.min_logvar_init:
            raise ValueError(f"min_logvar_gap={self.min_logvar_gap} must be in [0, max_logvar_init"
                             f" - min_logvar_init = {self.max_logvar_init - self.min_logvar_init})")
        if self.index_dim < 1 or self.num_index_samples < 1 or self.batch_size < 1:
            raise ValueError("index_dim, num_index_samples and batch_size must be >= 1")
        if self.num_bases < 1:
            raise ValueError(f"num_bases={self.num_bases} must be >= 1")

    @classmethod
    def from_saved(cls, fields: dict[str, Any]) -> EpinetConfig:
        """The config of a saved ``dataclasses.asdict`` (a checkpoint's ``config``), its lists
        back to tuples. A checkpoint written before ``planning_dtype`` had that name holds it
        as ``inference_dtype``; both name the one setting, so an old checkpoint loads."""
        saved: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
        if "inference_dtype" in saved and "planning_dtype" not in saved:
            saved["planning_dtype"] = saved.pop("inference_dtype")
        return cls(**saved)
