"""epinet_jax."""
