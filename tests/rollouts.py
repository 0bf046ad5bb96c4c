"""Recorded random-action transitions of a task's env, for the reward/termination tests."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pets_torch.tasks import Task


@dataclass
class Rollout:
    obs: np.ndarray  # [N, o] float64
    act: np.ndarray  # [N, a] as stepped (float32 as sampled, or widened to float64)
    next_obs: np.ndarray  # [N, o] float64
    reward: np.ndarray  # [N] float64
    terminated: np.ndarray  # [N] bool
    truncated: np.ndarray  # [N] bool


def collect(task: Task, seed: int, min_steps: int = 1000, float64_actions: bool = False) -> Rollout:
    """Random-action episodes, each reset with its own seed, until ``min_steps`` are had.

    ``float64_actions`` steps the env with float64 copies (gymnasium's MuJoCo envs compute the
    control cost in the action's dtype)."""
    env = task.make_env()
    env.action_space.seed(seed)
    rows: dict[str, list] = {k: [] for k in ("obs", "act", "next_obs", "reward", "term", "trunc")}
    episode = 0
    while len(rows["obs"]) < min_steps:
        obs, _ = env.reset(seed=seed + episode)
        episode += 1
        done = False
        while not done:
            act = env.action_space.sample()
            if float64_actions:
                act = act.astype(np.float64)
            next_obs, reward, term, trunc, _ = env.step(act)
            for k, v in zip(rows, (obs, act, next_obs, reward, term, trunc)):
                rows[k].append(v)
            obs, done = next_obs, term or trunc
    env.close()
    return Rollout(
        obs=np.asarray(rows["obs"], dtype=np.float64),
        act=np.asarray(rows["act"]),
        next_obs=np.asarray(rows["next_obs"], dtype=np.float64),
        reward=np.asarray(rows["reward"], dtype=np.float64),
        terminated=np.asarray(rows["term"], dtype=bool),
        truncated=np.asarray(rows["trunc"], dtype=bool),
    )
