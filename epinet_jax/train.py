"""Training: Gaussian NLL averaged over index samples, adam, optional holdout early stopping.

The PETS loop calls :func:`fit` once per trial on all data so far; ``params`` and the adam state
carry over between calls, the input normaliser is refit each call, the prior never changes.
"""
from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from epinet_jax.hyperparameters import EpinetConfig
from epinet_jax.network import Epinet, EpinetState, Params

OptState = Any
"""The optax adam state (a pytree mirroring ``params``)."""


@dataclass(frozen=True)
class FitResult:
    """Outcome of one :func:`fit` call: new parameters and what training did."""

    params: Params
    """Trained parameters (the best holdout epoch's when early stopping is on)."""
    state: EpinetState
    """Same prior as before, refit input normaliser."""
    opt_state: OptState
    """Adam state to pass to the next call."""
    train_loss: float
    """Mean training loss (NLL + weight decay + log-variance bound penalty) of the last epoch."""
    holdout_mse: float | None
    """Mean squared error of the base mean on the holdout set (best epoch); ``None`` without."""
    epochs: int
    """Epochs run (the last one partial when ``max_train_steps`` cut it)."""
    steps: int
    """Optimiser steps run."""
    epoch_losses: tuple[float, ...]
    """Mean training loss of every epoch run."""
    seconds: float
    """Wall time of the call."""


def make_optimizer(config: EpinetConfig) -> optax.GradientTransformation:
    """Plain adam: weight decay lives in the loss so that it can skip the prior and the biases."""
    return optax.adam(config.learning_rate)


def init_opt_state(net: Epinet, params: Params) -> OptState:
    """Fresh adam state for ``params``."""
    return make_optimizer(net.config).init(params)


def fit_normaliser(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Input statistics of ``x [M, in]``: ``(mean [in], std [in])`` float32, std < 1e-12 set to 1."""
    x = np.asarray(x, np.float64)  # float64 sums: M can reach 1e5 rows
    mean, std = x.mean(axis=0), x.std(axis=0)
    return mean.astype(np.float32), np.where(std < 1e-12, 1.0, std).astype(np.float32)


def target_scale(y: np.ndarray) -> np.ndarray:
    """Per-output scale of the index term, ``[out]`` float32: the targets' std, and 0 where a
    target never varied in ``y [M, out]`` (std < 1e-12). Such a target (the reacher's goal,
    whose delta is always 0) gives the epinet nothing to be uncertain about, and a unit-scale
    prior there would move a constant at every planned step."""
    std = np.asarray(y, np.float64).std(axis=0)
    return np.where(std < 1e-12, 0.0, std).astype(np.float32)


def weight_decay(net: Epinet, params: Params) -> jax.Array:
    """``sum_l wd_l * sum(W_l^2) / 2`` over base layers and learnable-epinet weights (no biases)."""
    cfg = net.config
    total = jnp.zeros((), jnp.float32)
    for wd, w in zip(cfg.weight_decays, net.base_weights(params)):
        total = total + wd * 0.5 * jnp.sum(w * w)
    for leaves in params["epinet"].values():
        for name, w in leaves.items():
            if name.startswith("w"):
                total = total + cfg.epinet_weight_decay * 0.5 * jnp.sum(w * w)
    return total


def loss_fn(net: Epinet, params: Params, state: EpinetState, x: jax.Array, y: jax.Array,
            z: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Total loss and NLL for ``x [B, in]``, ``y [B, out]``, each index of ``z [S, d]`` applied to
    the whole batch.

    NLL = mean over (S, B, out) of ``(mu - y)^2 exp(-lv) + lv``; total adds weight decay and
    ``c (sum(max_logvar) - sum(min_logvar))``, ``c = logvar_bound_penalty``.
    """
    mean, logvar, features = net.base(params, state, x)
    offsets = jax.vmap(lambda zk: net.index_term(params, state, features, zk))(z)
    mu = mean[None] + offsets
    nll = jnp.mean(jnp.square(mu - y[None]) * jnp.exp(-logvar)[None] + logvar[None])
    max_logvar, min_logvar = net.logvar_bounds(params)
    bounds = net.config.logvar_bound_penalty * jnp.sum(max_logvar - min_logvar)
    return nll + weight_decay(net, params) + bounds, nll


@functools.partial(jax.jit, static_argnums=0)
def train_step(net: Epinet, params: Params, state: EpinetState, opt_state: OptState,
               x: jax.Array, y: jax.Array, key: jax.Array
               ) -> tuple[Params, OptState, jax.Array, jax.Array]:
    """One adam step on batch ``x [B, in]``, ``y [B, out]``.

    Returns ``(params, opt_state, next_key, loss)``; the key is threaded so no caller stores one.
    """
    key, z_key = jax.random.split(key)
    z = net.sample_index(z_key, net.config.num_index_samples, x.dtype)
    (loss, _), grads = jax.value_and_grad(loss_fn, argnums=1, has_aux=True)(
        net, params, state, x, y, z)
    updates, opt_state = make_optimizer(net.config).update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state, key, loss


_EVAL_CHUNK = 1024
"""Rows per holdout evaluation call: a fixed shape, so a growing data set never re-traces."""


@functools.partial(jax.jit, static_argnums=0)
def _sum_squared_error(net: Epinet, params: Params, state: EpinetState, x: jax.Array,
                       y: jax.Array, mask: jax.Array) -> jax.Array:
    mean, _, _ = net.base(params, state, x)
    return jnp.sum(jnp.square(mean - y) * mask[:, None])


def holdout_mse(net: Epinet, params: Params, state: EpinetState, x: np.ndarray, y: np.ndarray
                ) -> float:
    """Mean squared error of the base mean on ``x [H, in]``, ``y [H, out]``."""
    total = 0.0
    for lo in range(0, x.shape[0], _EVAL_CHUNK):
        xc, yc = x[lo:lo + _EVAL_CHUNK], y[lo:lo + _EVAL_CHUNK]
        pad = _EVAL_CHUNK - xc.shape[0]
        mask = np.concatenate([np.ones(xc.shape[0], np.float32), np.zeros(pad, np.float32)])
        total += float(_sum_squared_error(net, params, state, np.pad(xc, ((0, pad), (0, 0))),
                                          np.pad(yc, ((0, pad), (0, 0))), mask))
    return total / (x.shape[0] * y.shape[1])


def _host_rng(key: jax.Array) -> np.random.Generator:
    # Shuffling runs on the host: jax would compile a permutation and gather for every new data
    # size M, i.e. on every PETS trial. The numpy stream is still a pure function of the jax key.
    return np.random.default_rng(np.asarray(jax.random.key_data(key)).ravel().tolist())


def epoch_order(key: jax.Array, num_rows: int, batch_size: int) -> np.ndarray:
    """Row order of one epoch, ``[ceil(M / B), B]``: a permutation wrapped round to fill the last
    batch, so every row is seen each epoch and the step always gets the same batch shape."""
    num_batches = -(-num_rows // batch_size)
    order = _host_rng(key).permutation(num_rows)
    return order[np.arange(num_batches * batch_size) % num_rows].reshape(num_batches, batch_size)


def split_holdout(key: jax.Array, num_rows: int, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """``(train_rows, holdout_rows)`` index arrays; holdout empty when ``fraction == 0``.

    Holds out ``round(fraction * M)`` rows, at least one and at most ``M - 1`` (the rule of
    ``pets_torch.ensemble.holdout_size`` too)."""
    num_holdout = 0
    if fraction > 0 and num_rows > 1:
        num_holdout = min(max(int(round(fraction * num_rows)), 1), num_rows - 1)
    order = _host_rng(key).permutation(num_rows)
    return order[num_holdout:], order[:num_holdout]


def fit(net: Epinet, params: Params, state: EpinetState, opt_state: OptState,
        x: jax.Array | np.ndarray, y: jax.Array | np.ndarray, key: jax.Array) -> FitResult:
    """Train on all data ``x [M, in]``, ``y [M, out]`` (float32, targets already processed).

    Refits the input normaliser and the index term's target scale on the training rows, then
    runs up to ``config.epochs`` epochs of ``ceil(M_train / batch_size)`` steps, at most
    ``config.max_train_steps`` steps in all. With ``holdout_fraction > 0`` a fixed random split is held
    out, training stops after ``patience`` epochs without improvement and the best params are kept.
    Changing ``M`` between calls compiles nothing new.
    """
    start = time.perf_counter()
    cfg = net.config
    # Host views (zero-copy for CPU arrays); batches are cut here and fed to the jitted step.
    x, y = np.asarray(x, np.float32), np.asarray(y, np.float32)
    if x.ndim != 2 or y.ndim != 2 or x.shape[0] != y.shape[0] or x.shape[0] == 0:
        raise ValueError(f"fit needs x [M, in] and y [M, out] with M > 0, got {x.shape}, {y.shape}")
    split_key, key = jax.random.split(key)
    train_rows, hold_rows = split_holdout(split_key, x.shape[0], cfg.holdout_fraction)
    x_train, y_train = x[train_rows], y[train_rows]
    x_hold, y_hold = x[hold_rows], y[hold_rows]
    use_holdout = hold_rows.size > 0
    # The statistics see the training rows only, so the holdout stays unseen (as in the ensemble).
    mean, std = fit_normaliser(x_train)
    placement = state.input_mean.sharding  # keep the statistics on the model's device
    target_std = target_scale(y_train)
    state = state._replace(input_mean=jax.device_put(mean, placement),
                           input_std=jax.device_put(std, placement),
                           target_std=jax.device_put(target_std, placement))

    best_params, best_mse, since_best = params, float("inf"), 0
    epoch_losses: list[float] = []
    steps_left = cfg.max_train_steps if cfg.max_train_steps is not None else np.inf
    steps = 0
    for _ in range(cfg.epochs):
        if steps_left <= 0:
            break
        key, shuffle_key, step_key = jax.random.split(key, 3)
        losses = []
        for rows in epoch_order(shuffle_key, x_train.shape[0], cfg.batch_size):
            if steps_left <= 0:
                break
            params, opt_state, step_key, loss = train_step(
                net, params, state, opt_state, x_train[rows], y_train[rows], step_key)
            losses.append(loss)
            steps_left -= 1
        steps += len(losses)
        epoch_losses.append(float(np.mean(jax.device_get(losses))))
        if use_holdout:
            mse = holdout_mse(net, params, state, x_hold, y_hold)
            if mse < best_mse:
                best_params, best_mse, since_best = params, mse, 0
            else:
                since_best += 1
                if since_best >= cfg.patience:
                    break
    if use_holdout:
        params = best_params
    return FitResult(
        params=params, state=state, opt_state=opt_state,
        train_loss=epoch_losses[-1] if epoch_losses else float("nan"),
        holdout_mse=best_mse if use_holdout else None,
        epochs=len(epoch_losses), steps=steps, epoch_losses=tuple(epoch_losses),
        seconds=time.perf_counter() - start,
    )
