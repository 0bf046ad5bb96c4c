"""The PETS loop (Chua et al. 2018, Algorithm 1 of the seed report)."""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np
import torch
from torch import Tensor

from pets_torch.buffer import ReplayBuffer, model_data
from pets_torch.dynamics import DynamicsModel
from pets_torch.mpc import MPCPlanner, PlannerConfig
from pets_torch.tasks.task import Task
from pets_torch.uncertainty import measure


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
    aleatoric: float | None = None
    """Mean predicted variance on this trial's transitions (model that planned it)."""
    epistemic: float | None = None
    """Mean epistemic JSD on this trial's transitions (model that planned it)."""
    heldout_nll: float | None = None
    """Predictive NLL of this trial's transitions before the model trained on them."""
    eval_return: float | None = None
    """Return of an extra episode planned without the epistemic bonus (``eval_every``)."""


FrameHook = Callable[[int], Callable[[Any], None] | None]
"""Given a trial number, a callable to run with the env after its reset and each step, or None."""


def run_episode(env, policy: Callable[[np.ndarray], np.ndarray], buffer: ReplayBuffer,
                max_steps: int, on_step: Callable[[], None] | None = None,
                on_frame: Callable[[Any], None] | None = None) -> tuple[float, list[float]]:
    """One episode; stores transitions in ``buffer``. Returns ``(return, seconds per policy call)``.

    ``on_frame(env)`` runs after the reset and after every step (e.g. to render a video frame)."""
    obs, _ = env.reset()
    if on_frame is not None:
        on_frame(env)
    total, times = 0.0, []
    for _ in range(max_steps):
        t0 = time.perf_counter()
        act = np.asarray(policy(obs), dtype=np.float32)
        times.append(time.perf_counter() - t0)
        next_obs, reward, terminated, truncated, _ = env.step(act)
        buffer.add(obs, act, next_obs)
        total += float(reward)
        obs = next_obs
        if on_frame is not None:
            on_frame(env)
        if on_step is not None:
            on_step()
        if terminated or truncated:
            break
    return total, times


def _generator_states(streams: Streams) -> dict[str, Tensor]:
    return {name: getattr(streams, name).get_state() for name in ("init", "train", "plan")}


def _env_rng(env) -> dict:
    return env.unwrapped.np_random.bit_generator.state


def _set_env_rng(env, state: dict) -> None:
    env.unwrapped.np_random.bit_generator.state = state


def run_pets(
    task: Task,
    model: DynamicsModel,
    planner_config: PlannerConfig,
    num_trials: int,
    streams: Streams,
    device: torch.device | str = "cpu",
    on_trial: Callable[[TrialResult], None] | None = None,
    on_step: Callable[[], None] | None = None,
    eval_every: int = 0,
    uncertainty_indices: int = 8,
    save_checkpoint: Callable[[dict[str, Any]], None] | None = None,
    resume: dict[str, Any] | None = None,
    frame_hook: FrameHook | None = None,
) -> list[TrialResult]:
    """Random rollout, then ``num_trials`` times: fit the model on all data, run one MPC episode.

    After each episode the model that planned it is scored on the new transitions (aleatoric,
    epistemic, predictive NLL with ``uncertainty_indices`` indices). Every ``eval_every`` trials
    (0: never) an extra episode is planned without the epistemic bonus, in its own env, and its
    transitions are not kept. ``on_trial`` is called as each trial ends (results are written as
    they come), then ``save_checkpoint`` with everything needed to continue: buffer, model and
    optimiser state, random generators and env RNGs. Passing that dict back as ``resume``
    continues after its trial with the same results as an uninterrupted run (on CPU).
    ``frame_hook(trial)`` may return a per-step callable for that trial's episode (videos); the
    env then renders to ``rgb_array`` (rendering leaves the simulation untouched).
    """
    env = task.make_env(render_mode=None if frame_hook is None else "rgb_array")
    env.reset(seed=streams.env_seed)
    low, high = task.action_bounds()
    evaluator = eval_env = None
    if eval_every:
        evaluator = MPCPlanner(task, model, replace(planner_config, epistemic_bonus=0.0),
                               streams.plan, device)
        eval_env = task.make_env()
        eval_env.reset(seed=streams.env_seed + 1)

    def checkpoint(trial: int) -> None:
        if save_checkpoint is not None:
            save_checkpoint({
                "trial": trial, "buffer": buffer.state(), "model": model.get_state(),
                "generators": _generator_states(streams), "env_rng": _env_rng(env),
                "eval_env_rng": _env_rng(eval_env) if eval_env is not None else None,
            })

    results: list[TrialResult] = []
    if resume is None:
        buffer = ReplayBuffer(task.obs_dim, task.act_dim)

        def random_policy(_obs: np.ndarray) -> np.ndarray:
            u = torch.rand(task.act_dim, generator=streams.plan, device=streams.plan.device).cpu()
            return (low + u * (high - low)).numpy()

        # The first reset already happened with the seed; run_episode resets again, continuing
        # the env's seeded RNG, so the whole run is a function of the seed.
        t0 = time.perf_counter()
        ret, _ = run_episode(env, random_policy, buffer, task.episode_length, on_step,
                             frame_hook(0) if frame_hook else None)
        results.append(TrialResult(0, len(buffer), ret, None, None, 0.0, None,
                                   time.perf_counter() - t0))
        if on_trial:
            on_trial(results[-1])
        checkpoint(0)
        first = 1
    else:
        buffer = ReplayBuffer.from_state(resume["buffer"])
        model.set_state(resume["model"])
        for name, state in resume["generators"].items():
            getattr(streams, name).set_state(state)
        _set_env_rng(env, resume["env_rng"])
        if eval_env is not None and resume["eval_env_rng"] is not None:
            _set_env_rng(eval_env, resume["eval_env_rng"])
        first = resume["trial"] + 1
    planner = MPCPlanner(task, model, planner_config, streams.plan, device)
    for trial in range(first, num_trials + 1):
        inputs, targets = model_data(task, *buffer.tensors(device=device))
        report = model.fit(inputs, targets, streams.train)
        planner.reset()
        start, t0 = len(buffer), time.perf_counter()
        ret, times = run_episode(env, planner.act, buffer, task.episode_length, on_step,
                                 frame_hook(trial) if frame_hook else None)
        episode_s = time.perf_counter() - t0
        new_inputs, new_targets = model_data(task, *buffer.tensors(start, device=device))
        alea, epi, nll = measure(model, new_inputs, new_targets, uncertainty_indices, streams.plan)
        eval_ret = None
        if evaluator is not None and trial % eval_every == 0:
            evaluator.reset()
            scratch = ReplayBuffer(task.obs_dim, task.act_dim)
            eval_ret, _ = run_episode(eval_env, evaluator.act, scratch, task.episode_length)
        result = TrialResult(trial, len(buffer), ret, report.train_loss, report.holdout_mse,
                             report.seconds, 1000 * float(np.mean(times)), episode_s,
                             alea, epi, nll, eval_ret)
        results.append(result)
        if on_trial:
            on_trial(result)
        checkpoint(trial)
    env.close()
    if eval_env is not None:
        eval_env.close()
    return results
