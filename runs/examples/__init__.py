"""Reward and termination functions for envs the project does not register, written the way a
researcher writes one for ``python -m runs.custom`` and :func:`runs.api.run`."""
