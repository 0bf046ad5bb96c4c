"""A :class:`~pets_torch.dynamics.DynamicsModel` that is the MuJoCo simulator itself.

Planning with it separates the planner from the model: whatever return CEM or iCEM reaches with
exact rollouts is what the optimiser can find, and a learned model that falls short of it is
at fault. Each prediction sets the task's own env to the state a particle's observation stands
for and calls the env's ``step``, so clipping, frame skip, integrator and observation are the
env's, not a re-implementation of them. One env step per particle per planning step: slow, for
small populations and short horizons (``docs/bench/exact_planner.py``).

The observation must be turned back into ``qpos``/``qvel`` (layouts in docs/design.md section 3):

- ``cartpole``, ``inverted_pendulum``, ``halfcheetah_gym``: obs is ``[qpos, qvel]``.
- ``reacher3d``: ``[qpos (10), qvel[:7]]``; the goal's velocity is 0 (it never moves).
- ``halfcheetah``: ``[velocity, qpos[1:], qvel]``; the root x, not observed, is set to 0 (the
  dynamics do not depend on it), so the next observation's velocity is ``x' / dt``, as the env
  computes it from ``x_t - x_{t-1}``.
- ``reacher_gym``: ``[cos q, sin q, target xy, qdot, fingertip - target]``; ``q`` by atan2.
- ``pusher``, ``pusher_gym``: ``[qpos[:7], qvel[:7], tip xyz, object xyz (, goal xyz)]``; the
  object's (and goal's) slide joints are solved from their observed positions, which are linear
  in them. Their velocities are not observed and are set to 0: the prediction is exact while the
  object rests (as it does until the arm reaches it) and approximate while it slides.

Angles recovered by atan2 may differ from the env's by a multiple of 2 pi; the joints concerned
are unlimited hinges, so the dynamics and the delta targets are the same.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import torch
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from numpy.typing import NDArray
from torch import Tensor

from pets_torch.dynamics import FitReport
from pets_torch.tasks.task import Task

Decoder = Callable[["SimulatorModel", NDArray[np.float64]],
                   tuple[NDArray[np.float64], NDArray[np.float64]]]
"""``(model, obs [o]) -> (qpos [nq], qvel [nv])``."""


@dataclass(frozen=True)
class SimulatorConfig:
    """Settings of :class:`SimulatorModel`."""

    logvar: float = -30.0
    """Log-variance returned for every target: a std of 3e-7, so that sampled particles follow
    the simulator to float32 precision while the planner's Gaussian arithmetic stays finite."""
    reset_seed: int = 0
    """Seed of the one ``reset`` that initialises the env (its state is overwritten per
    particle; only envs that draw something at reset, such as the reacher's goal, read it)."""


def _qpos_qvel(model: SimulatorModel, s: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    nq = model.nq
    return s[:nq].copy(), s[nq:].copy()


def _reacher3d(model: SimulatorModel, s: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    qvel = np.zeros(model.nv)
    qvel[:7] = s[10:17]
    return s[:10].copy(), qvel


def _reacher_gym(model: SimulatorModel, s: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    qpos = np.concatenate([np.arctan2(s[2:4], s[0:2]), s[4:6]])
    qvel = np.zeros(model.nv)
    qvel[:2] = s[6:8]
    return qpos, qvel


def _pusher(model: SimulatorModel, s: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    qpos, qvel = np.zeros(model.nq), np.zeros(model.nv)
    qpos[:7], qvel[:7] = s[:7], s[7:14]
    bodies = ("object", "goal") if s.shape[0] >= 23 else ("object",)
    for i, body in enumerate(bodies):
        origin, jac, joints = model.slide_map[body]
        pos = s[17 + 3 * i: 20 + 3 * i]
        qpos[joints] = np.linalg.lstsq(jac, pos - origin, rcond=None)[0]
    return qpos, qvel


def _cartpole_obs(inputs: Tensor) -> Tensor:
    """cartpole's ``[sin, cos, x, xdot, thetadot]`` -> ``[x, theta, xdot, thetadot]``."""
    theta = torch.atan2(inputs[:, 0:1], inputs[:, 1:2])
    return torch.cat([inputs[:, 2:3], theta, inputs[:, 3:5]], dim=-1)


def _halfcheetah_obs(inputs: Tensor) -> Tensor:
    """halfcheetah's ``[obs[1], sin obs[2], cos obs[2], obs[3:]]`` -> obs with ``obs[0] = 0``."""
    pitch = torch.atan2(inputs[:, 1:2], inputs[:, 2:3])
    return torch.cat([torch.zeros_like(pitch), inputs[:, 0:1], pitch, inputs[:, 3:]], dim=-1)


_LAYOUTS: dict[str, tuple[Callable[[Tensor], Tensor] | None, Decoder]] = {
    "cartpole": (_cartpole_obs, _qpos_qvel),
    "inverted_pendulum": (None, _qpos_qvel),
    "reacher3d": (None, _reacher3d),
    "reacher_gym": (None, _reacher_gym),
    "pusher": (None, _pusher),
    "pusher_gym": (None, _pusher),
    "halfcheetah": (_halfcheetah_obs, _qpos_qvel),  # obs[0] = 0 stands for the root x
    "halfcheetah_gym": (_halfcheetah_obs, _qpos_qvel),
}
"""Task name -> (inverse of its ``obs_preproc``, None for the identity; obs -> qpos, qvel)."""

SIMULATED_TASKS = tuple(_LAYOUTS)
"""Tasks :class:`SimulatorModel` can stand in for (every MuJoCo task of the registry)."""


def _body_position(model: mujoco.MjModel, data: mujoco.MjData, body: str, com: bool
                   ) -> NDArray[np.float64]:
    """Where an env observes ``body``: its centre of mass (gymnasium's ``get_body_com``, the
    v5 envs) or its frame origin (``body(...).xpos``, the PETS envs)."""
    return (data.body(body).subtree_com if com else data.body(body).xpos).copy()


class SimulatorModel:
    """Exact rollouts behind the planner's model protocol (see the module docstring).

    There is no epistemic index (``sample_index`` gives ``None``) and nothing to fit; every
    prediction is the simulator's next-state target ``targ_proc(obs, next_obs)`` with the fixed
    ``logvar`` of :class:`SimulatorConfig`.
    """

    def __init__(self, task: Task, config: SimulatorConfig = SimulatorConfig()) -> None:
        if task.name not in _LAYOUTS:
            raise ValueError(f"no simulator layout for task {task.name!r}; "
                             f"choose from: {', '.join(SIMULATED_TASKS)}")
        self.task, self.config = task, config
        self.in_dim, self.out_dim = task.model_in_dim, task.model_out_dim
        self._unpreproc, self._decode = _LAYOUTS[task.name]
        self._wrapped = task.make_env()
        env = self._wrapped.unwrapped
        if not isinstance(env, MujocoEnv):
            raise ValueError(f"task {task.name!r} is not a MuJoCo env")
        env.reset(seed=config.reset_seed)
        self.env: MujocoEnv = env
        self.nq, self.nv = env.model.nq, env.model.nv
        self.slide_map = self._slide_map() if task.name.startswith("pusher") else {}

    def _slide_map(self) -> dict[str, tuple[NDArray, NDArray, list[int]]]:
        """For the pusher's object and goal: the observed position at zero slide, its Jacobian
        ``[3, j]`` in the slide joints, and their qpos addresses (positions are linear in them:
        slides along fixed world axes)."""
        m = self.env.model
        d = mujoco.MjData(m)
        com = self.task.name == "pusher_gym"
        out = {}
        for body in ("object", "goal"):
            b = m.body(body).id
            joints = [int(m.jnt_qposadr[j]) for j in range(m.njnt) if m.jnt_bodyid[j] == b]
            d.qpos[:] = 0.0
            mujoco.mj_forward(m, d)
            origin = _body_position(m, d, body, com)
            columns = []
            for adr in joints:
                d.qpos[:] = 0.0
                d.qpos[adr] = 1.0
                mujoco.mj_forward(m, d)
                columns.append(_body_position(m, d, body, com) - origin)
            out[body] = (origin, np.stack(columns, axis=1), joints)
        return out

    def observation(self, inputs: Tensor) -> Tensor:
        """The observations ``[N, o]`` that model inputs ``[N, in]`` were made from (angles
        modulo 2 pi; unobserved, irrelevant parts such as halfcheetah's obs[0] set to 0)."""
        state = inputs[:, : self.in_dim - self.task.act_dim]
        return state if self._unpreproc is None else self._unpreproc(state)

    def state(self, obs: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """``(qpos [nq], qvel [nv])`` for one observation ``[o]`` (as :meth:`observation` gives)."""
        return self._decode(self, obs)

    def step(self, obs: Tensor, actions: Tensor) -> Tensor:
        """The simulator's next observations ``[N, o]`` (float64, on the CPU) from ``obs [N, o]``
        (as :meth:`observation` gives) and ``actions [N, a]``."""
        o = obs.detach().to("cpu", torch.float64).numpy()
        acts = actions.detach().to("cpu", torch.float64).numpy()
        out = np.empty((o.shape[0], self.task.obs_dim))
        env = self.env
        for n in range(o.shape[0]):
            qpos, qvel = self._decode(self, o[n])
            # Cleared so that a particle's prediction depends on its input alone, not on the
            # particle simulated before it (the solver warm-starts from this field).
            env.data.qacc_warmstart[:] = 0.0
            env.set_state(qpos, qvel)
            out[n] = env.step(acts[n])[0]
        return torch.from_numpy(out)

    def predict(self, inputs: Tensor, index: Any) -> tuple[Tensor, Tensor]:
        """``inputs [N, in]`` -> ``(target, logvar)``, each ``[N, out]`` (``index`` ignored)."""
        x = inputs.detach().to(torch.float64)
        obs = self.observation(x)
        next_obs = self.step(obs, x[:, self.in_dim - self.task.act_dim:]).to(inputs.device)
        target = self.task.targ_proc(obs, next_obs).to(inputs.dtype)
        return target, torch.full_like(target, self.config.logvar)

    def predict_expectation(self, inputs: Tensor) -> tuple[Tensor, Tensor]:
        """The same as :meth:`predict`: the simulator has no index to average over."""
        return self.predict(inputs, None)

    def predict_all(self, inputs: Tensor, num_indices: int, generator: torch.Generator
                    ) -> tuple[Tensor, Tensor]:
        """``num_indices`` identical predictions, each ``[K, N, out]`` (their JSD is 0)."""
        mean, logvar = self.predict(inputs, None)
        k = max(num_indices, 1)
        return mean.expand(k, -1, -1), logvar.expand(k, -1, -1)

    def predict_with_all(self, inputs: Tensor, index: Any, num_indices: int,
                         generator: torch.Generator) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """:meth:`predict` and :meth:`predict_all` from one simulation."""
        mean, logvar = self.predict(inputs, None)
        k = max(num_indices, 1)
        return mean, logvar, mean.expand(k, -1, -1), logvar.expand(k, -1, -1)

    def sample_index(self, num_candidates: int, num_particles: int,
                     generator: torch.Generator) -> None:
        """No epistemic index: ``None`` for every particle."""
        return None

    def group(self, index: Any) -> tuple[None, Any]:
        """Any row order is as fast."""
        return None, index

    def index_groups(self, index: Any, num_candidates: int, num_particles: int
                     ) -> tuple[Tensor, int]:
        """One group of every particle ``[C * P]`` (zeros), 1: no index tells them apart."""
        return torch.zeros(num_candidates * num_particles, dtype=torch.long), 1

    def fit(self, inputs: Tensor, targets: Tensor, generator: torch.Generator) -> FitReport:
        """Nothing to learn; reports zero loss and no epochs."""
        start = time.perf_counter()
        return FitReport(train_loss=0.0, holdout_mse=None, epochs=0,
                         seconds=time.perf_counter() - start)

    def get_state(self) -> dict[str, Any]:
        """Empty: the model has no learned state."""
        return {}

    def set_state(self, state: dict[str, Any]) -> None:
        """Nothing to restore."""

    def close(self) -> None:
        """Close the env it simulates with."""
        self._wrapped.close()
