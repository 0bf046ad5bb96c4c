"""The PETS loop (Chua et al. 2018, Algorithm 1; docs/design.md section 3.6)."""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch
from torch import Tensor

from pets_torch.buffer import ReplayBuffer, model_data
from pets_torch.dynamics import DynamicsModel
from pets_torch.mpc import MPCPlanner, PlannerConfig
from pets_torch.tasks.task import Task
from pets_torch.uncertainty import measure
from pets_torch.value import TerminalValue


@dataclass(frozen=True)
class Streams:
    """Independent random streams derived from one seed.

    Evaluation episodes and the uncertainty measurement draw from streams of their own, so
    turning ``eval_every`` on, or measuring with more indices, leaves the training trials as
    they were."""

    env_seed: int
    """Seed of the env's first reset (later resets continue its RNG)."""
    init: torch.Generator
    """Model initialisation."""
    train: torch.Generator
    """Bootstrap and minibatch order."""
    plan: torch.Generator
    """The training episodes' CEM samples, epistemic indices, aleatoric noise, and the
    random-rollout actions."""
    evaluate: torch.Generator
    """The evaluation episodes' planner (``eval_every``)."""
    measure: torch.Generator
    """Index samples of the per-trial uncertainty measurement."""

    @classmethod
    def from_seed(cls, seed: int, device: torch.device | str = "cpu") -> Streams:
        # generate_state(n)'s first words do not depend on n, so a stream added at the end
        # leaves the seeds of the others as they were.
        s = np.random.SeedSequence(seed).generate_state(6)
        gen = lambda k: torch.Generator(device=device).manual_seed(int(s[k]))  # noqa: E731
        return cls(int(s[0]), *(gen(k) for k in range(1, 6)))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The generators' field names."""
        return tuple(f.name for f in fields(cls) if f.name != "env_seed")

    def get_state(self) -> dict[str, Tensor]:
        """Every generator's state by field name (for a checkpoint)."""
        return {name: getattr(self, name).get_state() for name in self.names()}

    def set_state(self, states: dict[str, Tensor]) -> None:
        """Restore :meth:`get_state`; ValueError unless it holds exactly these generators."""
        _check_stream_names(states)
        for name, state in states.items():
            getattr(self, name).set_state(state)


def _check_stream_names(states: dict[str, Tensor]) -> None:
    if set(states) != set(Streams.names()):
        raise ValueError(f"the checkpoint holds the random streams {', '.join(sorted(states))}; "
                         f"this version has {', '.join(sorted(Streams.names()))} (it was made "
                         "by an older version)")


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
    bound_gap: float | None = None
    """Smallest ``max_logvar - min_logvar`` over output dimensions of the model that planned
    the trial (near 0 or falling: the variance head is collapsing)."""
    at_bound: float | None = None
    """Share of that model's predicted log-variances on this trial's transitions within
    :data:`~pets_torch.uncertainty.BOUND_TOLERANCE` of either bound."""
    value_mse: float | None = None
    """The terminal value's last fitting error before this trial (returns' units squared);
    None without a terminal value."""
    region_share: float | None = None
    """Share of this trial's steps taken from a state in the task's ``region_fn`` (the noisy
    TV's band); None for a task without one."""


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


def _env_rng(env) -> dict:
    return env.unwrapped.np_random.bit_generator.state


def _set_env_rng(env, state: dict) -> None:
    env.unwrapped.np_random.bit_generator.state = state


@dataclass(frozen=True)
class Hooks:
    """What a caller sees of a running loop; each may be None."""

    on_trial: Callable[[TrialResult], None] | None = None
    """Called as each trial ends (results are written as they come)."""
    on_step: Callable[[], None] | None = None
    """Called after every step of a trial's episode (a progress bar)."""
    save_checkpoint: Callable[[dict[str, Any]], None] | None = None
    """Called after ``on_trial`` with everything needed to continue the run (``run_pets``'s
    ``resume``): trial, buffer, model and optimiser state, random generators, env RNGs."""
    frame_hook: FrameHook | None = None
    """Given a trial number, a callable to run with the env after its reset and each step of
    that trial's episode (videos), or None; the env then renders to ``rgb_array``."""


def check_resumable(state: dict[str, Any]) -> None:
    """ValueError (one line) unless ``state`` is a checkpoint this version can continue."""
    missing = {"trial", "buffer", "model", "generators", "env_rng", "eval_env_rng"} - set(state)
    if missing:
        raise ValueError(f"the checkpoint lacks {', '.join(sorted(missing))}")
    _check_stream_names(state["generators"])


class _EvalEpisodes:
    """The ``eval_every`` episodes: planned with :meth:`PlannerConfig.for_evaluation` (no
    epistemic bonus, no index spread of ``index_spread_in`` ``train``), in an env of their own, from a stream of their
    own; their transitions are not kept."""

    def __init__(self, task: Task, model: DynamicsModel, planner_config: PlannerConfig,
                 streams: Streams, device: torch.device | str, every: int,
                 value: TerminalValue | None) -> None:
        self.task, self.every = task, every
        # the terminal value stays: it is the task's return, not a bonus
        self.planner = MPCPlanner(task, model, planner_config.for_evaluation(), streams.evaluate,
                                  device, value)
        self.env = task.make_env()
        self.env.reset(seed=streams.env_seed + 1)

    def episode(self, trial: int) -> float | None:
        """The evaluation return after ``trial``, if one is due."""
        if trial % self.every:
            return None
        self.planner.reset()
        scratch = ReplayBuffer(self.task.obs_dim, self.task.act_dim)
        ret, _ = run_episode(self.env, self.planner.act, scratch, self.task.episode_length)
        return ret


@dataclass
class _Run:
    """One run's moving parts, shared by its trials."""

    task: Task
    model: DynamicsModel
    streams: Streams
    device: torch.device | str
    hooks: Hooks
    env: Any
    """The training episodes' env."""
    buffer: ReplayBuffer
    """Every real transition so far (PETS's data set D)."""
    evaluation: _EvalEpisodes | None
    value: TerminalValue | None
    """The planners' terminal value (``PlannerConfig.terminal_value``), or None."""

    def episode(self, trial: int, policy: Callable[[np.ndarray], np.ndarray]) -> tuple[float, list[float]]:
        """One training episode of ``trial``, its transitions added to the buffer."""
        frames = self.hooks.frame_hook(trial) if self.hooks.frame_hook else None
        return run_episode(self.env, policy, self.buffer, self.task.episode_length,
                           self.hooks.on_step, frames)

    def finish(self, result: TrialResult) -> None:
        """Report a finished trial, then checkpoint the run after it."""
        if self.hooks.on_trial is not None:
            self.hooks.on_trial(result)
        if self.hooks.save_checkpoint is not None:
            eval_env = self.evaluation.env if self.evaluation is not None else None
            self.hooks.save_checkpoint({
                "trial": result.trial, "buffer": self.buffer.state(),
                "model": self.model.get_state(), "generators": self.streams.get_state(),
                "env_rng": _env_rng(self.env),
                "eval_env_rng": _env_rng(eval_env) if eval_env is not None else None,
                "value": self.value.get_state() if self.value is not None else None,
            })

    def close(self) -> None:
        self.env.close()
        if self.evaluation is not None:
            self.evaluation.env.close()


def _open(task: Task, model: DynamicsModel, planner_config: PlannerConfig, streams: Streams,
          device: torch.device | str, hooks: Hooks, eval_every: int) -> _Run:
    """The envs, seeded, and an empty buffer."""
    env = task.make_env(render_mode=None if hooks.frame_hook is None else "rgb_array")
    env.reset(seed=streams.env_seed)
    value = (TerminalValue(task, planner_config.terminal_value, streams.init, device)
             if planner_config.terminal_value is not None else None)
    evaluation = (_EvalEpisodes(task, model, planner_config, streams, device, eval_every, value)
                  if eval_every else None)
    return _Run(task, model, streams, device, hooks, env,
                ReplayBuffer(task.obs_dim, task.act_dim), evaluation, value)


def _random_trial(run: _Run) -> TrialResult:
    """Trial 0: one episode of uniformly random actions (from the planning stream)."""
    low, high = run.task.action_bounds()
    plan = run.streams.plan

    def random_policy(_obs: np.ndarray) -> np.ndarray:
        u = torch.rand(run.task.act_dim, generator=plan, device=plan.device).cpu()
        return (low + u * (high - low)).numpy()

    # The first reset already happened with the seed; the episode resets again, continuing
    # the env's seeded RNG, so the whole run is a function of the seed.
    t0 = time.perf_counter()
    ret, _ = run.episode(0, random_policy)
    result = TrialResult(0, len(run.buffer), ret, None, None, 0.0, None, time.perf_counter() - t0,
                         region_share=_region_share(run, 0))
    run.finish(result)
    return result


def _region_share(run: _Run, start: int) -> float | None:
    """Share of the steps from buffer row ``start`` on taken from a state in the task's
    region (``Task.region_fn``); None for a task without one."""
    if run.task.region_fn is None:
        return None
    visited = run.task.region_fn(run.buffer.tensors(start, device=run.device)[0])
    return float(visited.float().mean())


def _restore(run: _Run, state: dict[str, Any]) -> int:
    """Put a run back as ``state`` (a checkpoint) left it; returns the next trial."""
    check_resumable(state)
    run.buffer = ReplayBuffer.from_state(state["buffer"])
    run.model.set_state(state["model"])
    run.streams.set_state(state["generators"])
    _set_env_rng(run.env, state["env_rng"])
    if run.evaluation is not None and state["eval_env_rng"] is not None:
        _set_env_rng(run.evaluation.env, state["eval_env_rng"])
    if run.value is not None:
        if state.get("value") is None:
            raise ValueError("the checkpoint holds no terminal value, which this run plans with")
        run.value.set_state(state["value"])
    return state["trial"] + 1


def _mpc_trial(run: _Run, planner: MPCPlanner, trial: int, uncertainty_indices: int) -> TrialResult:
    """Fit the model on all data, run one MPC episode, score the model that planned it on the
    episode's transitions, and evaluate if due."""
    inputs, targets = model_data(run.task, *run.buffer.tensors(device=run.device))
    report = run.model.fit(inputs, targets, run.streams.train)
    value_mse = (run.value.fit(*run.buffer.tensors(device=run.device), run.streams.train)
                 if run.value is not None else None)
    planner.reset()
    start, t0 = len(run.buffer), time.perf_counter()
    ret, times = run.episode(trial, planner.act)
    episode_s = time.perf_counter() - t0
    new_inputs, new_targets = model_data(run.task, *run.buffer.tensors(start, device=run.device))
    scores = measure(run.model, new_inputs, new_targets, uncertainty_indices, run.streams.measure)
    share = _region_share(run, start)
    eval_ret = run.evaluation.episode(trial) if run.evaluation is not None else None
    result = TrialResult(trial, len(run.buffer), ret, report.train_loss, report.holdout_mse,
                         report.seconds, 1000 * float(np.mean(times)), episode_s,
                         scores.aleatoric, scores.epistemic, scores.nll, eval_ret,
                         scores.bound_gap, scores.at_bound, value_mse, share)
    run.finish(result)
    return result


def run_pets(
    task: Task,
    model: DynamicsModel,
    planner_config: PlannerConfig,
    num_trials: int,
    streams: Streams,
    device: torch.device | str = "cpu",
    *,
    hooks: Hooks = Hooks(),
    eval_every: int = 0,
    resume: dict[str, Any] | None = None,
    uncertainty_indices: int = 8,
) -> list[TrialResult]:
    """PETS: a random rollout, then ``num_trials`` times: fit the model on all data, run one
    MPC episode, add its transitions to the data.

    After each episode the model that planned it is scored on the new transitions (aleatoric,
    epistemic, predictive NLL with ``uncertainty_indices`` indices). Every ``eval_every`` trials
    (0: never) an extra episode is planned without the epistemic bonus, in its own env, and its
    transitions are not kept. With ``planner_config.terminal_value`` a value V is fitted on all data
    after the model, before each MPC episode, and both planners (the evaluation's too) add it at
    the horizon's end. ``hooks`` see each step and trial and receive a checkpoint after
    every trial; passing one back as ``resume`` continues after its trial with the same results
    as an uninterrupted run (on CPU). The training episodes plan with
    :meth:`PlannerConfig.for_training` (no index spread where it is for the evaluation
    episodes only).
    Returns the trials run by this call.
    """
    if planner_config.index_spread_in == "eval" and not eval_every:
        raise ValueError("index_spread_in 'eval' plans the evaluation episodes only, and "
                         "eval_every=0 runs none")
    run = _open(task, model, planner_config, streams, device, hooks, eval_every)
    try:
        if resume is None:
            results, first = [_random_trial(run)], 1
        else:
            results, first = [], _restore(run, resume)
        planner = MPCPlanner(task, model, planner_config.for_training(), streams.plan, device,
                             run.value)
        for trial in range(first, num_trials + 1):
            results.append(_mpc_trial(run, planner, trial, uncertainty_indices))
    finally:
        run.close()
    return results
