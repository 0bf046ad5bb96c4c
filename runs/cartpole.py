"""``python -m runs.cartpole``: PETS on the PETS paper's cartpole swing-up (or gymnasium's
InvertedPendulum-v5 balance task with ``--env inverted_pendulum``)."""
from __future__ import annotations

from runs.cli import main

ENVS = {
    "cartpole": "the PETS paper's swing-up, MuJoCo model in this repo, 200 steps",
    "inverted_pendulum": "gymnasium InvertedPendulum-v5, balance, terminates",
}

if __name__ == "__main__":
    main("python -m runs.cartpole", ENVS, "cartpole")
