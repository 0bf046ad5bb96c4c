"""Input standardisation, refit on all data before each training call."""
from __future__ import annotations

import torch
from torch import Tensor


class Normalizer:
    """Holds ``mean [d]`` and ``std [d]``; ``(x - mean) / std``. std below 1e-12 becomes 1."""

    def __init__(self, dim: int, device: torch.device | str = "cpu") -> None:
        self.mean = torch.zeros(dim, device=device)
        self.std = torch.ones(dim, device=device)

    def fit(self, data: Tensor) -> None:
        """Refit the statistics on ``data [M, d]``."""
        self.mean = data.mean(dim=0)
        std = data.std(dim=0, unbiased=False)
        self.std = torch.where(std < 1e-12, torch.ones_like(std), std)

    def __call__(self, x: Tensor) -> Tensor:
        return (x - self.mean) / self.std

    def state_dict(self) -> dict[str, Tensor]:
        return {"mean": self.mean.clone(), "std": self.std.clone()}

    def load_state_dict(self, state: dict[str, Tensor]) -> None:
        self.mean = state["mean"].clone()
        self.std = state["std"].clone()
