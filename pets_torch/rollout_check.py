"""Whether a model's uncertainty grows where its errors do, along the planner's own sequences.

What a planner needs is uncertainty where its candidates go, not on the data (docs/design.md
section 13): a model scored well on held-out transitions (:mod:`pets_torch.model_scores`) can still
be confidently wrong a few steps into the sequences CEM settles on. Here a set of action
sequences (the planner's final elites at one state: :attr:`pets_torch.mpc.MPCPlanner.last_plan`)
goes through the model as the planner sends it and through the simulator, step by step:

- predicted: K particles per sequence, each keeping one epistemic index for the whole horizon
  (TS-infinity: ``model.sample_index`` once, ``model.predict`` every step, the task's
  ``obs_preproc``/``obs_postproc``, as :func:`pets_torch.mpc.rollout_returns`). By default each
  particle propagates its index's mean with no aleatoric noise draw, so the spread over particles
  is the epistemic spread alone; ``noise=True`` samples the noise every step, as the planner does.
- real: each sequence stepped in the task's MuJoCo env (:class:`~pets_torch.simulator_model.
  SimulatorModel`'s), its state set once per sequence from the start state and then left to the
  simulator, so nothing the observation lacks is reset between steps.
- per (sequence, step): the error of the particles' mean against the real observation and the
  spread (std over particles), each divided per observation dimension by a scale (the std of the
  run's data, :func:`data_scale`) and root-mean-squared over dimensions. If the real observation
  were a draw from the predicted spread, error / spread would be about 1; far above 1 is an
  overconfident model where the planner goes.

Termination is not looked at: a task that ends early is still compared on every step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from pets_torch.dynamics import DynamicsModel
from pets_torch.model_scores import spearman
from pets_torch.simulator_model import SimulatorModel
from pets_torch.tasks.task import Task

PARTIAL_OBSERVATION_TASKS = ("pusher", "pusher_gym")
"""Tasks whose observation does not hold the whole simulator state: the pusher's object (and
goal) velocities are not observed, and a state decoded from an observation has them at 0."""

MuJoCoState = tuple[NDArray[np.float64], NDArray[np.float64]]
"""``(qpos [nq], qvel [nv])``."""


@dataclass(frozen=True)
class RolloutCheck:
    """Predicted against real rollouts of S action sequences of H steps from one state (float64
    tensors on the CPU; errors and spreads in units of :attr:`scale`)."""

    predicted_mean: Tensor
    """Mean over particles of the predicted observation ``[S, H, o]`` (step t: after t + 1
    actions)."""
    predicted_std: Tensor
    """Std over particles of the predicted observation ``[S, H, o]``."""
    real: Tensor
    """The simulator's observations ``[S, H, o]``."""
    scale: Tensor
    """Per observation dimension ``[o]``; dimensions with scale 0 are left out of every score."""
    error: Tensor
    """``rms_d((predicted_mean - real) / scale)`` per sequence and step ``[S, H]``."""
    spread: Tensor
    """``rms_d(predicted_std / scale)`` per sequence and step ``[S, H]``."""
    correlation: float
    """Pearson correlation of error and spread over every (sequence, step); NaN for fewer than 3
    pairs or where either is constant. Both usually grow with the step, so this is high for any model whose spread grows
    at all; :attr:`step_correlation` asks the sharper question."""
    rank_correlation: float
    """Spearman correlation of the same pairs."""
    step_correlation: Tensor
    """Pearson correlation of error and spread across the sequences at each step ``[H]``
    (whether the spread tells which sequences the model gets wrong); NaN for fewer than 3
    sequences or a constant error or spread."""
    num_particles: int
    """K, the particles per sequence."""
    noise: bool
    """Whether the particles drew the aleatoric noise every step."""

    @property
    def error_by_step(self) -> Tensor:
        """Mean error over sequences ``[H]``."""
        return self.error.mean(0)

    @property
    def spread_by_step(self) -> Tensor:
        """Mean spread over sequences ``[H]``."""
        return self.spread.mean(0)

    @property
    def ratio_by_step(self) -> Tensor:
        """Mean error over mean spread ``[H]`` (1: the spread is as large as the error;
        inf where the spread is 0 and the error is not)."""
        return self.error_by_step / self.spread_by_step


def pearson(a: Tensor, b: Tensor) -> float:
    """Pearson correlation of two ``[N]`` tensors; NaN for N < 3 (two points are always
    on a line: +-1 says nothing) or a constant one."""
    a, b = a.double().flatten(), b.double().flatten()
    if a.numel() < 3:
        return math.nan
    da, db = a - a.mean(), b - b.mean()
    denom = float(da.norm() * db.norm())
    return float((da * db).sum()) / denom if denom > 0 else math.nan


def data_scale(obs: Tensor, floor: float = 1e-6) -> Tensor:
    """Std over rows of observations ``[M, o]`` -> ``[o]`` (float64), 0 where below ``floor``
    (a dimension the data never vary, such as a fixed goal, cannot be a unit)."""
    std = obs.double().std(0, unbiased=False)
    return torch.where(std >= floor, std, torch.zeros_like(std))


@torch.no_grad()
def predicted_rollouts(task: Task, model: DynamicsModel, obs: Tensor, actions: Tensor,
                       num_particles: int, generator: torch.Generator, noise: bool = False
                       ) -> tuple[Tensor, Tensor]:
    """The model's TS-infinity rollouts of ``actions [S, H, a]`` from ``obs [o]``: K =
    ``num_particles`` particles per sequence, each with one index for the whole horizon ->
    ``(mean, std)`` over particles, each ``[S, H, o]`` (float64, CPU). ``noise`` adds the
    aleatoric draw every step."""
    s, h, _ = actions.shape
    actions = actions.to(obs.device, obs.dtype)
    index = model.sample_index(s, num_particles, generator)  # particle s * K + k
    acts = actions.repeat_interleave(num_particles, dim=0).transpose(0, 1)  # [H, S*K, a]
    state = obs.expand(s * num_particles, -1)
    states = []
    for t in range(h):
        x = torch.cat([task.obs_preproc(state), acts[t]], dim=-1)
        mean, logvar = model.predict(x, index)
        pred = mean.to(state.dtype)
        if noise:
            eps = torch.randn(pred.shape, generator=generator, device=pred.device)
            pred = pred + eps * torch.exp(0.5 * logvar.to(state.dtype))
        state = task.obs_postproc(state, pred)
        states.append(state)
    rollouts = torch.stack(states, 1).double().cpu().view(s, num_particles, h, -1)
    return rollouts.mean(1), rollouts.std(1, unbiased=False)


def decoded_state(sim: SimulatorModel, obs: Tensor) -> MuJoCoState:
    """The MuJoCo state an observation ``[o]`` stands for (what it does not hold, such as the
    pusher's object velocity, at 0)."""
    task = sim.task
    o = obs.detach().to("cpu", torch.float64).reshape(1, -1)
    x = torch.cat([task.obs_preproc(o), torch.zeros(1, task.act_dim, dtype=o.dtype)], dim=-1)
    return sim.state(sim.observation(x)[0].numpy())


def _set(sim: SimulatorModel, start: MuJoCoState) -> None:
    env = sim.env
    # as after a reset, so that a rollout does not depend on what was simulated before it
    env.data.qacc_warmstart[:] = 0.0
    env.set_state(start[0].copy(), start[1].copy())


def replayed_state(sim: SimulatorModel, first_obs: Tensor, actions: Tensor
                   ) -> tuple[MuJoCoState, NDArray[np.float64]]:
    """The MuJoCo state after ``actions [k, a]`` from an episode's first observation ``[o]``,
    and the observation there ``[o]``. At a reset the pusher's object rests, so the decoded
    first state is the whole state and the replay recovers the velocities later observations
    lack (to float32 rounding of the first observation; compare the result with the recorded
    observation before trusting it)."""
    _set(sim, decoded_state(sim, first_obs))
    out = first_obs.detach().to("cpu", torch.float64).numpy()
    for a in actions.detach().to("cpu", torch.float64).numpy():
        out = sim.env.step(a)[0]
    data = sim.env.data
    return (data.qpos.copy(), data.qvel.copy()), np.asarray(out, dtype=np.float64)


def real_rollouts(sim: SimulatorModel, actions: Tensor, start: MuJoCoState) -> Tensor:
    """The simulator's observations ``[S, H, o]`` (float64, CPU) along ``actions [S, H, a]``,
    each sequence from the MuJoCo state ``start``."""
    acts = actions.detach().to("cpu", torch.float64).numpy()
    out = np.empty((acts.shape[0], acts.shape[1], sim.task.obs_dim))
    for s in range(acts.shape[0]):
        _set(sim, start)
        for t in range(acts.shape[1]):
            out[s, t] = sim.env.step(acts[s, t])[0]
    return torch.from_numpy(out)


def compare(predicted_mean: Tensor, predicted_std: Tensor, real: Tensor, scale: Tensor,
            num_particles: int, noise: bool) -> RolloutCheck:
    """:class:`RolloutCheck` of predictions ``[S, H, o]`` against ``real [S, H, o]``, in units
    of ``scale [o]`` (dimensions with scale 0 left out)."""
    scale = scale.double().cpu()
    dims = scale > 0
    if not bool(dims.any()):
        raise ValueError("every observation dimension has scale 0: nothing to compare")
    unit = scale[dims]
    err = ((predicted_mean[..., dims] - real[..., dims]) / unit).pow(2).mean(-1).sqrt()
    spread = (predicted_std[..., dims] / unit).pow(2).mean(-1).sqrt()
    step_corr = torch.tensor([pearson(err[:, t], spread[:, t]) for t in range(err.shape[1])],
                             dtype=torch.float64)
    return RolloutCheck(
        predicted_mean=predicted_mean, predicted_std=predicted_std, real=real, scale=scale,
        error=err, spread=spread, correlation=pearson(err, spread),
        rank_correlation=spearman(err.flatten(), spread.flatten()) if err.numel() > 2 else math.nan,
        step_correlation=step_corr, num_particles=num_particles, noise=noise)


def check_rollouts(task: Task, model: DynamicsModel, sim: SimulatorModel, obs: Tensor,
                   actions: Tensor, scale: Tensor, generator: torch.Generator,
                   num_particles: int = 20, noise: bool = False,
                   start: MuJoCoState | None = None) -> RolloutCheck:
    """``model``'s rollouts of ``actions [S, H, a]`` from ``obs [o]`` (on the model's device)
    against the simulator's from ``start`` (default: the state ``obs`` decodes to,
    :func:`decoded_state`), in units of ``scale [o]`` (:func:`data_scale`)."""
    mean, std = predicted_rollouts(task, model, obs, actions, num_particles, generator, noise)
    real = real_rollouts(sim, actions, decoded_state(sim, obs) if start is None else start)
    return compare(mean, std, real, scale, num_particles, noise)
