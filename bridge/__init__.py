"""bridge: the only package importing both torch and jax.

DLPack conversion (:mod:`bridge.dlpack`) and :class:`EpinetDynamics`, which implements
``pets_torch.dynamics.DynamicsModel`` with the JAX epinet of :mod:`epinet_jax`
(:class:`EpinetEnsemble`: several of them, each its own base network).
"""
from bridge.dlpack import jax_device_for, jax_to_torch, torch_to_jax
from bridge.epinet_dynamics import EpinetDynamics, jax_key_from_generator
from bridge.epinet_ensemble import EpinetEnsemble

__all__ = ["EpinetDynamics", "EpinetEnsemble", "jax_device_for", "jax_key_from_generator", "jax_to_torch",
           "torch_to_jax"]
