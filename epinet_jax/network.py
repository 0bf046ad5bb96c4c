"""The epinet dynamics network: a Gaussian MLP base plus an index-dependent epinet and fixed prior.

Design after Osband et al., "Epistemic Neural Networks" (NeurIPS 2023) and DeepMind's ``enn``
library: the base exposes stop-gradient features ``[x, h_last]``; a small learnable MLP maps
``[features, z]`` and a prior MLP of the same hidden sizes with fixed random weights maps
``features`` (by default; ``[features, z]`` with ``EpinetConfig.prior_sees_index``) to
``out_dim x index_dim`` numbers, each dotted with ``z``. For a Gaussian dynamics model the index
term goes on the mean; the log-variance comes from the base alone (docs/design.md section 6.2).

Parameters are split by who may change them: ``params`` (base + learnable epinet) is exactly what the
optimiser updates; :class:`EpinetState` (prior weights + input normaliser) it never sees.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import haiku as hk
import jax
import jax.numpy as jnp
import numpy as np

from epinet_jax.hyperparameters import EpinetConfig

Params = dict
"""``{"base": haiku params, "epinet": haiku params}``: the trainable parameters."""


class EpinetState(NamedTuple):
    """What the network uses but the optimiser never updates."""

    prior: hk.Params
    """Fixed random weights of the prior network (bit-identical for the model's lifetime)."""
    input_mean: jax.Array
    """``[in]`` input mean, refit on all data before each training call."""
    input_std: jax.Array
    """``[in]`` input std (entries below 1e-12 replaced by 1)."""
    target_std: jax.Array
    """``[out]`` target std, refit with the inputs: the index term is scaled by it so that
    ``prior_scale`` is relative to each output's spread (dynamics deltas differ by orders of
    magnitude between state dimensions; an unscaled unit prior swamps the small ones); 0 for a
    target that never varied (:func:`epinet_jax.train.target_scale`)."""


def _pets_init(fan_in: int) -> hk.initializers.Initializer:
    # PETS initialisation: truncated normal (at 2 std) with std 1 / (2 sqrt(fan_in)).
    return hk.initializers.TruncatedNormal(stddev=1.0 / (2.0 * math.sqrt(fan_in)))


class Dense(hk.Module):
    """``hk.Linear``'s parameters (``w [in, out]``, ``b [out]``, same names and init) computed in
    the weight's dtype: float32 weights give exactly ``hk.Linear``'s ``x @ w + b``; bfloat16
    weights (the planning copy, :func:`with_base_dtype`) multiply bfloat16 inputs with float32
    accumulation, and the output, bias and what follows stay float32."""

    def __init__(self, size: int, w_init: hk.initializers.Initializer, name: str):
        super().__init__(name=name)
        self.size = size
        self.w_init = w_init

    def __call__(self, x: jax.Array) -> jax.Array:
        w = hk.get_parameter("w", [x.shape[-1], self.size], init=self.w_init)
        b = hk.get_parameter("b", [self.size], init=jnp.zeros)
        return jnp.dot(x.astype(w.dtype), w, preferred_element_type=jnp.float32) + b


def inverse_softplus(y: float) -> float:
    """``x`` with ``softplus(x) = y``, for ``y > 0``."""
    return y + math.log(-math.expm1(-y))


def upgrade_params(params: Params) -> Params:
    """``params`` with the log-variance bounds as ``(min_logvar, raw_logvar_gap)``: parameters
    saved with a free ``max_logvar`` (before the gap) are converted, ValueError where their
    bounds had crossed (no gap to keep); current parameters come back unchanged."""
    own = params["base"]["base"]
    if "max_logvar" not in own:
        return params
    gap = np.asarray(own["max_logvar"], np.float64) - np.asarray(own["min_logvar"], np.float64)
    if (gap <= 0).any():
        raise ValueError(f"the checkpoint's log-variance bounds have crossed on "
                         f"{int((gap <= 0).sum())} of {gap.size} output dimensions")
    raw_gap = (gap + np.log(-np.expm1(-gap))).astype(np.float32)
    base = {**params["base"], "base": {"min_logvar": own["min_logvar"], "raw_logvar_gap": raw_gap}}
    return {**params, "base": base}


class GaussianMLP(hk.Module):
    """Swish MLP to ``(mean, log-variance)`` with PETS' learnable soft log-variance bounds,
    the upper one kept above the lower one by a softplus gap."""

    def __init__(self, hidden: tuple[int, ...], out_dim: int, max_logvar_init: float,
                 min_logvar_init: float, min_logvar_gap: float = 0.0, name: str = "base"):
        super().__init__(name=name)
        self.hidden = hidden
        self.out_dim = out_dim
        self.max_logvar_init = max_logvar_init
        self.min_logvar_init = min_logvar_init
        self.min_logvar_gap = min_logvar_gap

    def __call__(self, x: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """``x [N, in]`` (normalised) -> ``mean [N, out]``, ``logvar [N, out]``, ``features [N, in+h]``."""
        h = x
        for i, size in enumerate(self.hidden):
            h = jax.nn.swish(Dense(size, _pets_init(h.shape[-1]), name=f"layer_{i}")(h))
        out = Dense(2 * self.out_dim, _pets_init(h.shape[-1]), name=f"layer_{len(self.hidden)}")(h)
        mean, raw_logvar = out[..., : self.out_dim], out[..., self.out_dim:]
        min_lv = hk.get_parameter("min_logvar", [self.out_dim],
                                  init=hk.initializers.Constant(self.min_logvar_init))
        # The upper bound is the lower one plus a softplus gap, so the two cannot cross (crossed
        # bounds pin every log-variance at the lower one, whatever the input).
        raw_gap = hk.get_parameter(
            "raw_logvar_gap", [self.out_dim], init=hk.initializers.Constant(
                inverse_softplus(self.max_logvar_init - self.min_logvar_init
                                 - self.min_logvar_gap)))
        max_lv = min_lv + self.min_logvar_gap + jax.nn.softplus(raw_gap)
        logvar = max_lv - jax.nn.softplus(max_lv - raw_logvar)
        logvar = min_lv + jax.nn.softplus(logvar - min_lv)
        features = jax.lax.stop_gradient(jnp.concatenate([x, h], axis=-1))
        return mean, logvar, features


class IndexMLP(hk.Module):
    """Relu MLP over ``[features, z]`` (or ``features`` alone) whose ``[out, index_dim]`` output
    is dotted with ``z``.

    Relu (as in ``enn``) makes the prior grow linearly away from the data, which is where the
    epistemic spread should grow.
    """

    def __init__(self, hidden: tuple[int, ...], out_dim: int, index_dim: int,
                 index_in_hidden: bool, name: str, zero_output: bool = False):
        super().__init__(name=name)
        self.hidden = hidden
        self.out_dim = out_dim
        self.index_dim = index_dim
        self.index_in_hidden = index_in_hidden
        self.zero_output = zero_output

    def __call__(self, features: jax.Array, z: jax.Array) -> jax.Array:
        """``features [N, F]``, ``z [N, d]`` or ``[d]`` (shared) -> ``[N, out]``."""
        num_features = features.shape[-1]
        sizes = (*self.hidden, self.out_dim * self.index_dim)
        fan_in = num_features + (self.index_dim if self.index_in_hidden else 0)
        w0 = hk.get_parameter("w_in", [fan_in, sizes[0]],
                              init=hk.initializers.VarianceScaling(1.0, "fan_in", "truncated_normal"))
        b0 = hk.get_parameter("b_in", [sizes[0]], init=jnp.zeros)
        # The first layer on [features, z] is written as two matmuls so that under vmap over z the
        # features half is computed once instead of once per index.
        h = features @ w0[:num_features] + b0
        if self.index_in_hidden:
            h = h + z @ w0[num_features:]
        for i, size in enumerate(sizes[1:]):
            last = i == len(sizes) - 2
            w_init = hk.initializers.Constant(0.0) if last and self.zero_output else None
            h = hk.Linear(size, w_init=w_init, name=f"layer_{i + 1}")(jax.nn.relu(h))
        h = h.reshape(*h.shape[:-1], self.out_dim, self.index_dim)
        return jnp.einsum("...od,...d->...o", h, z)


def with_base_dtype(params: Params, dtype: str) -> Params:
    """The planning copy of ``params``: the base network's weight matrices cast to ``dtype``
    (``float32`` returns ``params`` itself). Its biases and log-variance bounds and the whole
    epinet stay float32, so :class:`Dense` multiplies in ``dtype`` and adds in float32."""
    if dtype == "float32":
        return params
    base = {name: {**leaves, "w": leaves["w"].astype(dtype)} if "w" in leaves else leaves
            for name, leaves in params["base"].items()}
    return {**params, "base": base}


@functools.cache
def _transforms(in_dim: int, out_dim: int, config: EpinetConfig):
    base = hk.without_apply_rng(hk.transform(
        lambda x: GaussianMLP(config.hidden, out_dim, config.max_logvar_init,
                              config.min_logvar_init, config.min_logvar_gap)(x)))

    def index_mlp(name: str, index_in_hidden: bool, zero_output: bool) -> hk.Transformed:
        return hk.without_apply_rng(hk.transform(
            lambda f, z: IndexMLP(config.epinet_hidden, out_dim, config.index_dim,
                                  index_in_hidden, name=name, zero_output=zero_output)(f, z)))

    return (base, index_mlp("epinet", True, config.zero_init_epinet),
            index_mlp("prior", config.prior_sees_index, False))


@dataclass(frozen=True)
class IndexDistribution:
    """The reference distribution of the epistemic index, ``z ~ N(loc, scale^2 I_dim)`` (the
    paper's P_Z): its one definition. Training draws it on a JAX key (:meth:`sample`); the
    bridge draws standard normals on the planner's torch generator and maps them through
    :meth:`from_standard`, so one ``--seed`` drives the planning draws and both frameworks
    sample this one distribution."""

    dim: int
    """Size of one index vector (``config.index_dim``)."""
    loc: float = 0.0
    """Mean of every coordinate."""
    scale: float = 1.0
    """Standard deviation of every coordinate."""

    def from_standard(self, eps: Any) -> Any:
        """``eps [..., dim]`` of N(0, 1) draws, of any array library -> indices of this
        distribution, the same array type and dtype (at ``loc`` 0 and ``scale`` 1, ``eps``
        itself, bit for bit)."""
        return self.loc + self.scale * eps

    def sample(self, key: jax.Array, num: int, dtype: jnp.dtype = jnp.float32) -> jax.Array:
        """``num`` indices drawn from ``key``, ``[num, dim]`` in ``dtype``."""
        return self.from_standard(jax.random.normal(key, (num, self.dim), dtype))


@dataclass(frozen=True)
class Epinet:
    """Network spec (hashable, so it is the static argument of the jitted functions).

    Holds no parameters and no random keys: those are passed explicitly.
    """

    in_dim: int
    """Model input size."""
    out_dim: int
    """Target size (mean and log-variance each)."""
    config: EpinetConfig
    """Architecture and training settings."""

    @property
    def index(self) -> IndexDistribution:
        """The epistemic index's distribution, which training and planning both draw."""
        return IndexDistribution(self.config.index_dim)

    @property
    def feature_dim(self) -> int:
        """Size of the base features ``[x, h_last]``."""
        return self.in_dim + self.config.hidden[-1]

    def base_weights(self, params: Params) -> list[jax.Array]:
        """Weight matrices of the base layers in order (last = output layer)."""
        by_layer = {name.rsplit("/", 1)[-1]: leaves for name, leaves in params["base"].items()}
        return [by_layer[f"layer_{i}"]["w"] for i in range(len(self.config.hidden) + 1)]

    def logvar_bounds(self, params: Params) -> tuple[jax.Array, jax.Array]:
        """The learnable soft bounds ``(max_logvar [out], min_logvar [out])``, ``max = min +
        min_logvar_gap + softplus(raw_logvar_gap)``."""
        own = params["base"]["base"]
        return (own["min_logvar"] + self.config.min_logvar_gap
                + jax.nn.softplus(own["raw_logvar_gap"]), own["min_logvar"])

    def sample_index(self, key: jax.Array, num: int, dtype: jnp.dtype = jnp.float32) -> jax.Array:
        """``num`` epistemic indices drawn from ``key`` (:attr:`index`), ``[num, index_dim]``
        in ``dtype``."""
        return self.index.sample(key, num, dtype)

    def init(self, key: jax.Array) -> tuple[Params, EpinetState]:
        """Fresh ``(params, state)``; the prior weights drawn here never change afterwards."""
        base_t, epinet_t, prior_t = _transforms(self.in_dim, self.out_dim, self.config)
        k_base, k_epinet, k_prior = jax.random.split(key, 3)
        x = jnp.zeros((1, self.in_dim), jnp.float32)
        f = jnp.zeros((1, self.feature_dim), jnp.float32)
        z = jnp.zeros((1, self.config.index_dim), jnp.float32)
        params = {"base": base_t.init(k_base, x), "epinet": epinet_t.init(k_epinet, f, z)}
        state = EpinetState(
            prior=prior_t.init(k_prior, f, z),
            input_mean=jnp.zeros((self.in_dim,), jnp.float32),
            input_std=jnp.ones((self.in_dim,), jnp.float32),
            target_std=jnp.ones((self.out_dim,), jnp.float32),
        )
        return params, state

    def base(self, params: Params, state: EpinetState, x: jax.Array
             ) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Raw ``x [N, in]`` -> base ``mean [N, out]``, ``logvar [N, out]``, ``features [N, F]``."""
        base_t, _, _ = _transforms(self.in_dim, self.out_dim, self.config)
        x = (x - state.input_mean) / state.input_std
        return base_t.apply(params["base"], x)

    def index_term(self, params: Params, state: EpinetState, features: jax.Array, z: jax.Array
                   ) -> jax.Array:
        """Epinet mean offset ``(learnable(f, z) + prior_scale * sg(prior(f, z))) * target_std``,
        ``[N, out]``.

        ``z`` is ``[N, d]`` (one index per row) or ``[d]`` (one index shared by all rows).
        """
        _, epinet_t, prior_t = _transforms(self.in_dim, self.out_dim, self.config)
        learnable = epinet_t.apply(params["epinet"], features, z)
        prior = jax.lax.stop_gradient(prior_t.apply(state.prior, features, z))
        return (learnable + self.config.prior_scale * prior) * state.target_std

    def apply(self, params: Params, state: EpinetState, x: jax.Array, z: jax.Array
              ) -> tuple[jax.Array, jax.Array]:
        """``x [N, in]``, ``z [N, d]`` -> ``(mean, logvar)``, each ``[N, out]``."""
        mean, logvar, features = self.base(params, state, x)
        return mean + self.index_term(params, state, features, z), logvar
