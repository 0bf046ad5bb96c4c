"""``EpinetDynamics``: the JAX epinet behind pets_torch's ``DynamicsModel`` protocol.

Tensors cross by DLPack both ways (zero-copy for contiguous float32). Each ``predict`` is one jitted
JAX call, compiled once per batch size; the only host synchronisation is DLPack's wait for the
result. The epistemic index is a float32 tensor ``[N, index_dim]`` of N(0, 1) draws made with the
caller's ``torch.Generator``, so one ``--seed`` drives both frameworks.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np
import torch
from torch import Tensor

import epinet_jax
from bridge.dlpack import jax_device_for, jax_to_torch, torch_to_jax
from epinet_jax import Epinet, EpinetConfig, EpinetState
from pets_torch.dynamics import FitReport


def jax_key_from_generator(generator: torch.Generator) -> jax.Array:
    """A jax PRNG key drawn from ``generator`` (advances it by one draw)."""
    seed = int(torch.randint(2**31, (1,), generator=generator, device=generator.device))
    return jax.random.PRNGKey(seed)


def _to_tensors(tree: Any) -> Any:
    """A pytree of jax arrays as CPU torch tensors of the same dtype and bits (a checkpoint holds
    tensors, which load without full pickle)."""
    return jax.tree.map(lambda a: torch.from_numpy(np.array(a)), tree)


def _leaf_array(leaf: Any) -> np.ndarray:
    """A checkpoint leaf (a :func:`_to_tensors` tensor, or a numpy array of older checkpoints)
    as numpy, bits unchanged."""
    return leaf.detach().cpu().numpy() if isinstance(leaf, Tensor) else np.asarray(leaf)


def check_saved_config(saved: dict[str, Any], config: EpinetConfig) -> None:
    """ValueError naming each field where a checkpoint's config differs from ``config``, but
    for the planning dtype: the learned state is float32 whatever it is, so a run moved to
    another CPU resumes in another one (``--resume --dtype``)."""
    saved_config = dataclasses.replace(EpinetConfig.from_saved(saved),
                                       planning_dtype=config.planning_dtype)
    if saved_config != config:
        diff = ", ".join(
            f"{f.name}={getattr(saved_config, f.name)!r} (this model: {getattr(config, f.name)!r})"
            for f in dataclasses.fields(EpinetConfig)
            if getattr(saved_config, f.name) != getattr(config, f.name))
        raise ValueError(f"checkpoint config differs from this model's: {diff}")


class EpinetDynamics:
    """Gaussian epinet dynamics model ``p(target | x, z)``, ``z ~ N(0, I_index_dim)``.

    Holds parameters, the fixed prior and the adam state (all jax arrays on the jax twin of
    ``device``); holds no random key: ``fit``/``sample_index``/``predict_all`` take a generator.
    """

    def __init__(self, in_dim: int, out_dim: int, config: EpinetConfig = EpinetConfig(),
                 seed: int | jax.Array = 0, device: torch.device | str = "cpu"):
        """``seed``: an int or a jax PRNG key for the initial weights (prior included)."""
        if config.num_bases != 1:
            raise ValueError(f"num_bases={config.num_bases}: several bases are an "
                             "EpinetEnsemble (bridge.epinet_ensemble)")
        self.in_dim = in_dim
        self.out_dim = out_dim
        self.config = config
        self.device = torch.device(device)
        self._jax_device = jax_device_for(self.device)
        self._net = Epinet(in_dim, out_dim, config)
        key = jax.random.PRNGKey(int(seed)) if isinstance(seed, (int, np.integer)) else seed
        params, state = self._net.init(key)
        self._set_params(jax.device_put(params, self._jax_device))
        self._state = jax.device_put(state, self._jax_device)
        self._opt_state = jax.device_put(
            epinet_jax.init_opt_state(self._net, self._params), self._jax_device)

    @property
    def index_dim(self) -> int:
        """Size of one epistemic index vector."""
        return self.config.index_dim

    @property
    def network(self) -> Epinet:
        """The JAX network spec (for calling :mod:`epinet_jax` directly)."""
        return self._net

    @property
    def params(self) -> tuple[epinet_jax.Params, EpinetState]:
        """Current ``(params, state)`` jax pytrees (read-only use)."""
        return self._params, self._state

    @property
    def planning_params(self) -> tuple[epinet_jax.Params, EpinetState]:
        """The ``(params, state)`` every prediction uses: :attr:`params` with the base weights
        in ``config.planning_dtype`` (the same arrays in float32)."""
        return self._plan_params, self._state

    def logvar_bounds(self) -> tuple[Tensor, Tensor]:
        """The learned soft bounds ``(max_logvar [out], min_logvar [out])`` as torch tensors."""
        max_lv, min_lv = self._net.logvar_bounds(self._params)
        return torch.from_numpy(np.array(max_lv)), torch.from_numpy(np.array(min_lv))

    def planning_mlps(self) -> list[tuple[int, tuple[int, ...], str]]:
        """The MLPs one planning pass runs, in order, as ``(groups, sizes, dtype)``: the base
        ``(in, *hidden, 2 out)`` in ``config.planning_dtype``, then the learnable epinet and the
        prior, ``(inputs, *epinet_hidden, out * index_dim)`` in float32 (what a benchmark sizes
        its matmul bound by)."""
        cfg, features = self.config, self._net.feature_dim
        head = (*cfg.epinet_hidden, self.out_dim * cfg.index_dim)
        prior_in = features + (cfg.index_dim if cfg.prior_sees_index else 0)
        return [(1, (self.in_dim, *cfg.hidden, 2 * self.out_dim), cfg.planning_dtype),
                (1, (features + cfg.index_dim, *head), "float32"),
                (1, (prior_in, *head), "float32")]

    def _set_params(self, params: epinet_jax.Params) -> None:
        self._params = params
        self._plan_params = epinet_jax.with_base_dtype(params, self.config.planning_dtype)

    def fit(self, inputs: Tensor, targets: Tensor, generator: torch.Generator) -> FitReport:
        """Train on all data ``inputs [M, in]``, ``targets [M, out]`` (float64 is cast to float32).

        Refits the input normaliser; params and adam state carry over from the previous call.
        """
        self._check_rows(inputs, "inputs", self.in_dim)
        self._check_rows(targets, "targets", self.out_dim)
        key = jax_key_from_generator(generator)
        result = epinet_jax.fit(
            self._net, self._params, self._state, self._opt_state,
            torch_to_jax(inputs, allow_cast=True), torch_to_jax(targets, allow_cast=True), key)
        self._set_params(result.params)
        self._state, self._opt_state = result.state, result.opt_state
        return FitReport(train_loss=result.train_loss, holdout_mse=result.holdout_mse,
                         epochs=result.epochs, seconds=result.seconds, steps=result.steps)

    def sample_index(self, num_candidates: int, num_particles: int,
                     generator: torch.Generator) -> Tensor:
        """``[C * P, index_dim]`` float32 N(0, 1) indices on ``device`` (particle ``c * P + p``)."""
        return self._draw_index(num_candidates * num_particles, generator)

    def _draw_index(self, num: int, generator: torch.Generator) -> Tensor:
        """``num`` indices of the network's distribution (:attr:`epinet_jax.Epinet.index`),
        ``[num, index_dim]`` float32 on ``device``: standard normals drawn on ``generator``'s
        device and mapped by the distribution, for planning particles, the uncertainty
        measures and the bonus alike, so one ``--seed`` gives one stream."""
        eps = torch.randn(num, self.index_dim, generator=generator, device=generator.device)
        return self._net.index.from_standard(eps).to(self.device)

    def group(self, index: Tensor) -> tuple[None, Tensor]:
        """Any row order is as fast for the epinet: ``(None, index)``."""
        return None, index

    def index_groups(self, index: Tensor, num_candidates: int,
                     num_particles: int) -> tuple[Tensor, int]:
        """Each particle its own group, ``p`` for particle ``c * P + p`` ``[N]``, and ``P``: the
        index ``z`` is continuous, so no two particles carry the same one."""
        particle = torch.arange(num_particles, device=index.device)
        return particle.repeat(num_candidates), num_particles

    def predict(self, inputs: Tensor, index: Tensor) -> tuple[Tensor, Tensor]:
        """``inputs [N, in]`` float32, ``index [N, index_dim]`` -> ``(mean, logvar)`` ``[N, out]``."""
        self._check_index(inputs, index)
        mean, logvar = epinet_jax.predict(self._net, self._plan_params, self._state,
                                          torch_to_jax(inputs), torch_to_jax(index))
        return jax_to_torch(mean), jax_to_torch(logvar)

    def predict_expectation(self, inputs: Tensor) -> tuple[Tensor, Tensor]:
        """Index-free base output ``(mean, logvar)``, each ``[N, out]`` (the ``z = 0`` prediction)."""
        self._check_rows(inputs, "inputs", self.in_dim)
        mean, logvar = epinet_jax.predict_base(self._net, self._plan_params, self._state,
                                               torch_to_jax(inputs))
        return jax_to_torch(mean), jax_to_torch(logvar)

    def predict_all(self, inputs: Tensor, num_indices: int, generator: torch.Generator
                    ) -> tuple[Tensor, Tensor]:
        """``num_indices`` fresh indices at the same inputs, base computed once:
        ``(mean, logvar)``, each ``[K, N, out]``. The log-variance does not depend on the
        index, so it comes back as one ``[N, out]`` array broadcast over ``K`` (a stride-0 view,
        read-only use), which :func:`pets_torch.uncertainty.epistemic_jsd` turns into its
        shared-variance closed form."""
        self._check_rows(inputs, "inputs", self.in_dim)
        z = self._draw_index(num_indices, generator)
        mean, logvar = epinet_jax.predict_many(
            self._net, self._plan_params, self._state, torch_to_jax(inputs), torch_to_jax(z))
        return jax_to_torch(mean), jax_to_torch(logvar).expand(num_indices, -1, -1)

    def predict_with_all(self, inputs: Tensor, index: Tensor, num_indices: int,
                         generator: torch.Generator) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """:meth:`predict` and :meth:`predict_all` in one jitted call with the base computed
        once: ``(mean, logvar)`` ``[N, out]``, then ``(all_mean, all_logvar)`` ``[K, N, out]``
        (``all_logvar`` the broadcast view of ``logvar``)."""
        self._check_index(inputs, index)
        z = self._draw_index(num_indices, generator)
        mean, logvar, many = epinet_jax.predict_with_many(
            self._net, self._plan_params, self._state, torch_to_jax(inputs), torch_to_jax(index),
            torch_to_jax(z))
        logvar = jax_to_torch(logvar)
        return jax_to_torch(mean), logvar, jax_to_torch(many), logvar.expand(num_indices, -1, -1)

    def get_state(self) -> dict[str, Any]:
        """Checkpoint of tensors, numbers, strings, lists and dicts only: CPU tensor copies of
        params, prior, normaliser and adam state (the adam state as its list of leaves)."""
        return {
            "in_dim": self.in_dim,
            "out_dim": self.out_dim,
            "config": dataclasses.asdict(self.config),
            "params": _to_tensors(self._params),
            "state": _to_tensors(self._state._asdict()),
            "opt_state": _to_tensors(jax.tree.leaves(self._opt_state)),
        }

    def set_state(self, checkpoint: dict[str, Any]) -> None:
        """Restore a :meth:`get_state` checkpoint taken from a model of the same shape and config
        (but for its planning dtype, which casts the parameters only for planning)."""
        if (checkpoint["in_dim"], checkpoint["out_dim"]) != (self.in_dim, self.out_dim):
            raise ValueError("checkpoint dims differ from this model's")
        check_saved_config(checkpoint["config"], self.config)

        def restore(saved: Any, like: Any) -> Any:
            leaves, treedef = jax.tree.flatten(like)
            saved_leaves = [_leaf_array(leaf) for leaf in jax.tree.leaves(saved)]
            if ([(np.shape(s), s.dtype) for s in saved_leaves]
                    != [(np.shape(l), l.dtype) for l in leaves]):  # device_put would cast
                raise ValueError("checkpoint array shapes or dtypes differ from this model's")
            return jax.device_put(jax.tree.unflatten(treedef, saved_leaves), self._jax_device)

        # (A checkpoint from before the bounds' gap parameterisation holds max_logvar.)
        self._set_params(restore(epinet_jax.upgrade_params(checkpoint["params"]), self._params))
        self._state = restore(EpinetState(**checkpoint["state"]), self._state)
        self._opt_state = restore(checkpoint["opt_state"], self._opt_state)

    def _check_index(self, inputs: Tensor, index: Tensor) -> None:
        self._check_rows(inputs, "inputs", self.in_dim)
        if index.shape != (inputs.shape[0], self.index_dim):
            raise ValueError(f"index must be [N={inputs.shape[0]}, {self.index_dim}], "
                             f"got {tuple(index.shape)}")

    @staticmethod
    def _check_rows(t: Tensor, name: str, width: int) -> None:
        if t.ndim != 2 or t.shape[1] != width:
            raise ValueError(f"{name} must be [N, {width}], got {tuple(t.shape)}")
