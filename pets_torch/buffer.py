"""Replay buffer of real transitions, and their conversion to model data."""
from __future__ import annotations

from typing import cast

import numpy as np
import torch
from torch import Tensor

from pets_torch.tasks.task import Task


class ReplayBuffer:
    """Growing float32 storage of ``(obs, act, next_obs)``; keeps every transition (PETS trains on
    all data)."""

    def __init__(self, obs_dim: int, act_dim: int, capacity: int = 1024) -> None:
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.act = np.zeros((capacity, act_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, act: np.ndarray, next_obs: np.ndarray) -> None:
        """Append one transition."""
        if self.size == self.obs.shape[0]:
            for name in ("obs", "act", "next_obs"):
                old = getattr(self, name)
                setattr(self, name, np.concatenate([old, np.zeros_like(old)]))
        self.obs[self.size], self.act[self.size], self.next_obs[self.size] = obs, act, next_obs
        self.size += 1

    def tensors(self, start: int = 0, device: torch.device | str = "cpu") -> tuple[Tensor, Tensor, Tensor]:
        """``(obs [M, o], act [M, a], next_obs [M, o])`` from transition ``start`` on."""
        sl = slice(start, self.size)
        return cast("tuple[Tensor, Tensor, Tensor]",
                    tuple(torch.as_tensor(a[sl], device=device) for a in (self.obs, self.act, self.next_obs)))

    def state(self) -> dict[str, Tensor]:
        """The stored transitions as CPU tensors, for checkpoints (which hold tensors, not
        numpy arrays: loading those would need full pickle)."""
        return {name: torch.from_numpy(getattr(self, name)[: self.size].copy())
                for name in ("obs", "act", "next_obs")}

    @classmethod
    def from_state(cls, state: dict[str, Tensor | np.ndarray]) -> ReplayBuffer:
        """The buffer :meth:`state` saved (tensors on any device, or numpy arrays)."""
        arrays = {name: _numpy(state[name]) for name in ("obs", "act", "next_obs")}
        size = len(arrays["obs"])
        buf = cls(arrays["obs"].shape[1], arrays["act"].shape[1], max(1024, size))
        for name, values in arrays.items():
            getattr(buf, name)[:size] = values
        buf.size = size
        return buf


def _numpy(values: Tensor | np.ndarray) -> np.ndarray:
    return values.detach().cpu().numpy() if isinstance(values, Tensor) else np.asarray(values)


def model_data(task: Task, obs: Tensor, act: Tensor, next_obs: Tensor) -> tuple[Tensor, Tensor]:
    """Model inputs ``concat(obs_preproc(obs), act) [M, in]`` and targets ``targ_proc [M, out]``."""
    inputs = torch.cat([task.obs_preproc(obs), act], dim=-1)
    return inputs, task.targ_proc(obs, next_obs)
