"""epinet_jax: a haiku epinet dynamics model (Osband et al., "Epistemic Neural Networks", 2023).

Pure JAX; never imports torch (``bridge`` connects it to ``pets_torch``).
"""
from epinet_jax.config import EpinetConfig
from epinet_jax.network import Epinet, EpinetState, Params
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

__all__ = [
    "EpinetConfig", "Epinet", "EpinetState", "Params",
    "predict", "predict_base", "predict_many", "predict_with_many",
    "FitResult", "fit", "fit_normaliser", "init_opt_state", "loss_fn", "make_optimizer",
    "target_scale", "train_step", "weight_decay",
]
