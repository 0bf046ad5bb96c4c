"""The PETS loop (Chua et al. 2018, Algorithm 1 of the seed report)."""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np
import torch

from pets_torch.buffer import ReplayBuffer, model_data
from pets_torch.dynamics import DynamicsModel
from pets_torch.mpc import MPCPlanner, PlannerConfig
from pets_torch.tasks.task import Task


@dataclass(frozen=True)
class Streams:
    """Independent random streams derived from one seed."""

    env_seed: int
    """Seed of the env's first reset (later resets continue its RNG)."""
    init: torch.Generator
    """Model initialisation."""
    train: torch.Generator
    """Bootstrap and minibatch order."""
    plan: torch.Generator
    """CEM samples, epistemic indices, aleatoric noise, random-rollout actions."""

    @classmethod
    def from_seed(cls, seed: int, device: torch.device | str = "cpu") -> "Streams":
        s = np.random.SeedSequence(seed).generate_state(4)
        gen = lambda k: torch.Generator(device=device).manual_seed(int(s[k]))  # noqa: E731
        return cls(int(s[0]), gen(1), gen(2), gen(3))


@dataclass(frozen=True)
class TrialResult:
    """One finished trial (trial 0 is the random-action rollout)."""

    trial: int
    env_steps: int
    """Real transitions collected so far, this trial included."""
    ret: float
    """Undiscounted return of the episode."""
    model_loss: float | None
    holdout_mse: float | None
    train_s: float
    plan_ms_per_step: float | None
    episode_s: float


def run_episode(env, policy: Callable[[np.ndarray], np.ndarray], buffer: ReplayBuffer,
                max_steps: int, on_step: Callable[[], None] | None = None) -> tuple[float, list[float]]:
    """One episode; stores transitions in ``buffer``. Returns ``(return, seconds per policy call)``."""
    obs, _ = env.reset()
    total, times = 0.0, []
    for _ in range(max_steps):
        t0 = time.perf_counter()
        act = np.asarray(policy(obs), dtype=np.float32)
        times.append(time.perf_counter() - t0)
        next_obs, reward, terminated, truncated, _ = env.step(act)
        buffer.add(obs, act, next_obs)
        total += float(reward)
        obs = next_obs
        if on_step is not None:
            on_step()
        if terminated or truncated:
            break
    return total, times


def run_pets(
    task: Task,
    model: DynamicsModel,
    planner_config: PlannerConfig,
    num_trials: int,
    streams: Streams,
    device: torch.device | str = "cpu",
    on_trial: Callable[[TrialResult], None] | None = None,
    on_step: Callable[[], None] | None = None,
) -> list[TrialResult]:
    """Random rollout, then ``num_trials`` times: fit the model on all data, run one MPC episode.

    ``on_trial`` is called as each trial ends (so results are written as they come).
    """
    env = task.make_env()
    env.reset(seed=streams.env_seed)
    buffer = ReplayBuffer(task.obs_dim, task.act_dim)
    low, high = task.action_bounds()

    def random_policy(_obs: np.ndarray) -> np.ndarray:
        u = torch.rand(task.act_dim, generator=streams.plan, device=streams.plan.device).cpu()
        return (low + u * (high - low)).numpy()

    # The first reset already happened with the seed; run_episode resets again, continuing the
    # env's seeded RNG, so the whole run is a function of the seed.
    results = []
    t0 = time.perf_counter()
    ret, _ = run_episode(env, random_policy, buffer, task.episode_length, on_step)
    results.append(TrialResult(0, len(buffer), ret, None, None, 0.0, None, time.perf_counter() - t0))
    if on_trial:
        on_trial(results[-1])
    planner = MPCPlanner(task, model, planner_config, streams.plan, device)
    for trial in range(1, num_trials + 1):
        inputs, targets = model_data(task, *buffer.tensors(device=device))
        report = model.fit(inputs, targets, streams.train)
        planner.reset()
        t0 = time.perf_counter()
        ret, times = run_episode(env, planner.act, buffer, task.episode_length, on_step)
        result = TrialResult(trial, len(buffer), ret, report.train_loss, report.holdout_mse,
                             report.seconds, 1000 * float(np.mean(times)), time.perf_counter() - t0)
        results.append(result)
        if on_trial:
            on_trial(result)
    env.close()
    return results
