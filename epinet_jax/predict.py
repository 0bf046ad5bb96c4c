"""Jitted prediction functions; the network spec is the static first argument.

Each compiles once per input shape, so a planner calling with a fixed ``N`` never re-traces.
"""
from __future__ import annotations

import functools

import jax

from epinet_jax.network import Epinet, EpinetState, Params


@functools.partial(jax.jit, static_argnums=0)
def predict(net: Epinet, params: Params, state: EpinetState, x: jax.Array, z: jax.Array
            ) -> tuple[jax.Array, jax.Array]:
    """One index per row: ``x [N, in]``, ``z [N, d]`` -> ``(mean, logvar)``, each ``[N, out]``."""
    return net.apply(params, state, x, z)


@functools.partial(jax.jit, static_argnums=0)
def predict_base(net: Epinet, params: Params, state: EpinetState, x: jax.Array
                 ) -> tuple[jax.Array, jax.Array]:
    """Index-free base output ``x [N, in]`` -> ``(mean, logvar)``, each ``[N, out]``.

    Equals ``predict`` at ``z = 0`` (the index term ends in a dot product with ``z``). Used as the
    "expectation": close to, not exactly, the mean over ``z ~ N(0, I)``, since the head's hidden
    layers see ``z`` too.
    """
    mean, logvar, _ = net.base(params, state, x)
    return mean, logvar


def _many(net: Epinet, params: Params, state: EpinetState, x: jax.Array, z: jax.Array
          ) -> tuple[jax.Array, jax.Array]:
    mean, logvar, features = net.base(params, state, x)
    return _many_means(net, params, state, mean, features, z), logvar


def _many_means(net: Epinet, params: Params, state: EpinetState, mean: jax.Array,
                features: jax.Array, z: jax.Array) -> jax.Array:
    """Base ``mean [N, out]`` plus the index term of each of ``z [K, d]``: ``[K, N, out]``."""
    offsets = jax.vmap(lambda zk: net.index_term(params, state, features, zk))(z)
    return mean[None] + offsets


@functools.partial(jax.jit, static_argnums=0)
def predict_many(net: Epinet, params: Params, state: EpinetState, x: jax.Array, z: jax.Array
                 ) -> tuple[jax.Array, jax.Array]:
    """``K`` indices at the same inputs, base computed once.

    ``x [N, in]``, ``z [K, d]`` -> ``mean [K, N, out]``, ``logvar [N, out]`` (shared by all ``z``).
    """
    return _many(net, params, state, x, z)


@functools.partial(jax.jit, static_argnums=0)
def predict_with_many(net: Epinet, params: Params, state: EpinetState, x: jax.Array,
                      z: jax.Array, z_many: jax.Array
                      ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """:func:`predict` and :func:`predict_many` at the same inputs with the base computed once.

    ``x [N, in]``, ``z [N, d]`` (one index per row), ``z_many [K, d]`` -> ``mean [N, out]``,
    ``logvar [N, out]``, ``many_mean [K, N, out]``.
    """
    mean, logvar, features = net.base(params, state, x)
    own = mean + net.index_term(params, state, features, z)
    return own, logvar, _many_means(net, params, state, mean, features, z_many)
