"""bridge: the only package importing both torch and jax.

DLPack conversion (:mod:`bridge.dlpack`) and :class:`EpinetDynamics`, which implements
``pets_torch.dynamics.DynamicsModel`` with the JAX epinet of :mod:`epinet_jax`.
"""
from bridge.dlpack import jax_device_for, jax_to_torch, torch_to_jax
from bridge.epinet_dynamics import EpinetDynamics, jax_key_from_generator

__all__ = ["EpinetDynamics", "jax_device_for", "jax_key_from_generator", "jax_to_torch",
           "torch_to_jax"]
