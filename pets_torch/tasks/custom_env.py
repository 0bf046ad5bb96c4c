"""A task made from any gymnasium env with Box spaces plus a torch reward (and termination)
written for batches of states: the route for an env of one's own, without a registry entry.

The model-side functions are the defaults of :class:`~pets_torch.tasks.task.Task`: identity
``obs_preproc``, delta targets (``targ_proc = next - obs``, ``obs_postproc = obs + delta``).
Sizes, action box and episode length are read off the env (its ``TimeLimit``), so they cannot
disagree with it. :func:`probe` runs the functions on real transitions before any trial, so a
wrong shape, dtype or device is one line up front rather than a traceback inside the planner.
"""
from __future__ import annotations

import copy
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import Tensor

from pets_torch.tasks.task import RewardFn, Task, TerminationFn, never_terminates

CUSTOM_PREFIX = "custom_"
"""Every custom task's name starts with this (registered tasks' names never do), so that the
tools reading a run directory know it holds a custom env's run."""

PROBE_STEPS = 32
"""Random-action transitions the reward and termination are checked on."""

EnvFactory = Callable[[str | None], gym.Env]
"""``factory(render_mode) -> env``: a fresh env each call."""


def task_name(env_id: str) -> str:
    """The task name of env ``env_id``: ``custom_`` and the id in lower case, every run of other
    characters than letters and digits one ``_`` (``Pendulum-v1`` -> ``custom_pendulum_v1``)."""
    slug = re.sub(r"[^a-z0-9]+", "_", env_id.lower()).strip("_")
    return CUSTOM_PREFIX + (slug or "env")


@dataclass(frozen=True)
class EnvTask(Task):
    """A :class:`Task` whose envs come from a factory instead of ``gymnasium.make(env_id)``
    (an env instance given to the API is copied, not re-made from an id)."""

    env_factory: EnvFactory | None = None
    """Makes a fresh env (the loop makes one for training, one for evaluation); None:
    ``gymnasium.make(env_id)`` as any task."""

    def make_env(self, render_mode: str | None = None) -> gym.Env:
        """A fresh env truncated at ``episode_length`` steps."""
        if self.env_factory is None:
            return super().make_env(render_mode)
        return gym.wrappers.TimeLimit(self.env_factory(render_mode), self.episode_length)


def copying_factory(env: gym.Env) -> EnvFactory:
    """A factory of deep copies of ``env`` (which is left untouched); the copies keep its
    render mode, so asking another one is a ValueError."""
    def make(render_mode: str | None = None) -> gym.Env:
        if render_mode is not None and render_mode != env.render_mode:
            raise ValueError(f"the env instance renders in mode {env.render_mode!r}, not "
                             f"{render_mode!r}; make it with render_mode={render_mode!r}")
        return copy.deepcopy(env)

    return make


def box_spaces(env: gym.Env, label: str) -> tuple[int, int, tuple[float, ...], tuple[float, ...]]:
    """``(obs_dim, act_dim, action_low, action_high)`` of ``env``; ValueError (one line, naming
    ``label``) unless both spaces are flat Boxes and the action box is bounded."""
    obs_space, act_space = env.observation_space, env.action_space
    for kind, space in (("observation", obs_space), ("action", act_space)):
        if not isinstance(space, gym.spaces.Box):
            raise ValueError(f"{label}: its {kind} space is {space}, not a gymnasium Box; PETS "
                             "models and plans real vectors")
        if len(space.shape) != 1:
            raise ValueError(f"{label}: its {kind} space has shape {space.shape}, not a flat "
                             "vector (flatten it with gymnasium.wrappers.FlattenObservation)")
    # both are Boxes: checked above
    assert isinstance(obs_space, gym.spaces.Box) and isinstance(act_space, gym.spaces.Box)
    low, high = act_space.low.astype(np.float64), act_space.high.astype(np.float64)
    if not (np.isfinite(low).all() and np.isfinite(high).all()):
        raise ValueError(f"{label}: its action box {act_space} is unbounded; the planner samples "
                         "actions within finite bounds (wrap the env with "
                         "gymnasium.wrappers.RescaleAction or clip its box)")
    return (int(obs_space.shape[0]), int(act_space.shape[0]), tuple(float(x) for x in low),
            tuple(float(x) for x in high))


def time_limit(env: gym.Env) -> int | None:
    """The env's ``TimeLimit`` (its spec's ``max_episode_steps``, or the outermost wrapper's), or
    None where it has none."""
    spec = getattr(env, "spec", None)
    if spec is not None and spec.max_episode_steps is not None:
        return int(spec.max_episode_steps)
    while isinstance(env, gym.Wrapper):
        if isinstance(env, gym.wrappers.TimeLimit):
            return int(env._max_episode_steps)
        env = env.env
    return None


def custom_task(env: gym.Env, env_id: str, reward_fn: RewardFn,
                termination_fn: TerminationFn | None = None, *, episode_length: int | None = None,
                env_kwargs: tuple[tuple[str, Any], ...] = (),
                env_factory: EnvFactory | None = None, label: str | None = None) -> Task:
    """The task of ``env`` (an instance, used only to read its spaces and time limit) with the
    given functions, identity ``obs_preproc`` and delta targets.

    ``env_id`` names the env in run directories and, without ``env_factory``, is what
    ``gymnasium.make`` builds it from (with ``env_kwargs``). ``episode_length`` overrides the
    env's ``TimeLimit``; one of the two must exist. ValueError (one line naming ``label``,
    default ``env_id``) for spaces PETS cannot plan in (:func:`box_spaces`)."""
    label = label or env_id
    obs_dim, act_dim, low, high = box_spaces(env, label)
    steps = episode_length or time_limit(env)
    if steps is None:
        raise ValueError(f"{label}: the env has no TimeLimit (max_episode_steps); give the "
                         "episode length")
    return EnvTask(name=task_name(env_id), env_id=env_id, obs_dim=obs_dim, act_dim=act_dim,
                   episode_length=steps, action_low=low, action_high=high, reward_fn=reward_fn,
                   termination_fn=termination_fn or never_terminates, env_kwargs=env_kwargs,
                   env_factory=env_factory)


@dataclass(frozen=True)
class ProbeReport:
    """How a task's functions compare with its env on random transitions (:func:`probe`)."""

    transitions: int
    """Transitions compared."""
    reward_max_abs_diff: float
    """``max |reward_fn - env reward|`` over them."""
    reward_worst: int
    """The transition where it is largest (0-based, in stepping order)."""
    reward_env: float
    """The env's reward there."""
    reward_fn: float
    """``reward_fn``'s there."""
    termination_mismatches: int
    """Transitions where ``termination_fn`` and the env's ``terminated`` disagree."""
    termination_first: int | None
    """The first of those, or None."""

    def reward_differs(self, atol: float = 1e-4, rtol: float = 1e-4) -> bool:
        """Whether the reward differs by more than float32 rounding of the observations can
        explain (``atol + rtol * |env reward|`` at the worst transition)."""
        return self.reward_max_abs_diff > atol + rtol * abs(self.reward_env)

    def warnings(self, env_id: str) -> list[str]:
        """One line per function that disagrees with the env."""
        lines = []
        if self.reward_differs():
            lines.append(
                f"the reward function differs from {env_id}'s own reward on {self.transitions} "
                f"random transitions: max abs difference {self.reward_max_abs_diff:.4g} at "
                f"transition {self.reward_worst} (env {self.reward_env:.6g}, function "
                f"{self.reward_fn:.6g}); PETS plans with the function")
        if self.termination_mismatches:
            lines.append(
                f"the termination function disagrees with {env_id}'s terminated on "
                f"{self.termination_mismatches} of {self.transitions} random transitions "
                f"(first at transition {self.termination_first})")
        return lines


def _check_output(out: Any, what: str, n: int, device: torch.device,
                  dtype: torch.dtype | None) -> Tensor:
    """``out`` if it is a ``[n]`` tensor on ``device`` of ``dtype`` (bool when None); ValueError
    (one line naming ``what``) otherwise."""
    kind = "bool" if dtype is None else str(dtype).removeprefix("torch.")
    if not isinstance(out, Tensor):
        raise ValueError(f"{what} returned a {type(out).__name__}, not a torch tensor [{n}] of "
                         f"{kind}")
    if tuple(out.shape) != (n,):
        raise ValueError(f"{what} returned shape {list(out.shape)} on a batch of {n}, not [{n}]")
    want = torch.bool if dtype is None else dtype
    if out.dtype != want:
        inputs = "" if dtype is None else f" on {kind} inputs"
        raise ValueError(f"{what} returned dtype {str(out.dtype).removeprefix('torch.')}"
                         f"{inputs}, not {kind}")
    if out.device != device:
        raise ValueError(f"{what} returned a tensor on {out.device}, not on its inputs' device "
                         f"{device}")
    return out


def _call(fn: Callable[..., Any], what: str, *args: Tensor) -> Any:
    """``fn(*args)``; an exception in it becomes a ValueError of one line naming ``what``."""
    try:
        with torch.inference_mode():  # as the planner calls it
            return fn(*args)
    except Exception as err:  # noqa: BLE001 - anything a user's function raises
        message = str(err).strip().splitlines()
        raise ValueError(f"{what} raised {type(err).__name__} on a probe batch"
                         + (f": {message[0]}" if message else "")) from None


def probe(task: Task, generator: torch.Generator, device: torch.device | str = "cpu",
          steps: int = PROBE_STEPS, reset_seed: int = 0,
          names: tuple[str, str] = ("the reward function", "the termination function"),
          ) -> ProbeReport:
    """Run ``task``'s env for ``steps`` uniformly random actions (from ``generator``, on the CPU
    stream of any device's generator), then call the reward and termination on the batch of
    those transitions (``[steps, o]``, float32, on ``device``) as the planner would.

    ValueError (one line, naming the function by ``names``) when either raises or returns
    anything but a ``[steps]`` tensor on ``device`` (float32 for the reward, bool for the
    termination). Returns how they compare with the env's reward and ``terminated``."""
    env = task.make_env()
    try:
        low, high = task.action_bounds()
        obs, _ = env.reset(seed=reset_seed)
        rows: list[tuple[np.ndarray, np.ndarray, np.ndarray, float, bool]] = []
        for _ in range(steps):
            u = torch.rand(task.act_dim, generator=generator, device=generator.device).cpu()
            act = (low + u * (high - low)).numpy()
            next_obs, reward, terminated, truncated, _ = env.step(act)
            rows.append((np.asarray(obs), act, np.asarray(next_obs), float(reward),
                         bool(terminated)))
            obs = next_obs
            if terminated or truncated:
                obs, _ = env.reset()
    finally:
        env.close()
    device = torch.device(device)
    batch = [torch.as_tensor(np.stack([r[k] for r in rows]), dtype=torch.float32, device=device)
             for k in range(3)]
    reward = _check_output(_call(task.reward_fn, names[0], *batch), names[0], steps, device,
                           torch.float32)
    done = _check_output(_call(task.termination_fn, names[1], *batch), names[1], steps, device,
                         None)
    env_reward = torch.tensor([r[3] for r in rows], dtype=torch.float64)
    diff = (reward.double().cpu() - env_reward).abs()
    diff = torch.where(torch.isnan(diff), torch.full_like(diff, math.inf), diff)  # NaN is worst
    worst = int(diff.argmax())
    mismatch = (done.cpu() != torch.tensor([r[4] for r in rows])).nonzero().flatten()
    return ProbeReport(transitions=steps, reward_max_abs_diff=float(diff[worst]),
                       reward_worst=worst, reward_env=float(env_reward[worst]),
                       reward_fn=float(reward[worst]), termination_mismatches=len(mismatch),
                       termination_first=int(mismatch[0]) if len(mismatch) else None)
