"""The ``DynamicsModel`` protocol: an epistemic neural network ``f(x, z)`` seen by the planner.

Both models behind it are ENNs (docs/design.md section 1): the ensemble's epistemic index ``z`` is a
member id in ``{0..B-1}``, the epinet's a vector ``z ~ N(0, I_d)``. The planner draws indices with
:meth:`DynamicsModel.sample_index`, keeps them for the whole plan (TS-infinity) or redraws them every
step (TS1), and never looks inside them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import torch
from torch import Tensor


@dataclass(frozen=True)
class FitReport:
    """What one call of :meth:`DynamicsModel.fit` did."""

    train_loss: float
    """Mean training loss of the last epoch (Gaussian NLL form, plus penalties)."""
    holdout_mse: float | None
    """Mean squared error of the mean on the holdout set; ``None`` without holdout."""
    epochs: int
    """Epochs actually run (fewer than asked when early stopping fired)."""
    seconds: float
    """Wall time of the call."""
    steps: int = 0
    """Gradient steps run (minibatches per member), at most the model's ``max_train_steps``."""


@runtime_checkable
class DynamicsModel(Protocol):
    """A Gaussian one-step model ``p(target | x, z)`` with an epistemic index ``z``.

    ``x`` is the model input ``concat(obs_preproc(obs), act)`` of size ``in_dim``; outputs are the
    mean and log-variance of the target, each ``[N, out_dim]``.
    """

    in_dim: int
    out_dim: int

    def fit(self, inputs: Tensor, targets: Tensor, generator: torch.Generator) -> FitReport:
        """Train on all data ``inputs [M, in]``, ``targets [M, out]`` (refits normalisation)."""
        ...

    def sample_index(
        self, num_candidates: int, num_particles: int, generator: torch.Generator
    ) -> Any:
        """Draw epistemic indices for ``num_candidates * num_particles`` particles.

        Particle ``n = c * P + p`` (candidate-major). An ensemble gives each member exactly
        ``P / B`` particles of every candidate.
        """
        ...

    def group(self, index: Any) -> tuple[Tensor | None, Any]:
        """A row order the model evaluates fastest in, and ``index`` in that order:
        ``predict(x[order], grouped)`` equals ``predict(x, index)[order]``. ``order`` is ``None``
        when any order is as fast (the planner then keeps its own). The planner reorders its
        particles once per plan under TS-infinity, so :meth:`predict` needs no per-step gather."""
        ...

    def index_groups(self, index: Any, num_candidates: int,
                     num_particles: int) -> tuple[Tensor, int]:
        """Which particles of a candidate carry the same epistemic index, for a plan score over
        indices (``PlannerConfig.index_spread_weight``): ``index`` as :meth:`sample_index` drew
        it for ``num_candidates`` C of ``num_particles`` P each -> ``(group [C * P], G)``, each particle's
        group in ``0..G-1`` in the drawn (candidate-major) order, every group holding ``P / G``
        particles of every candidate. An ensemble's groups are its members; an index that no two
        particles share (the epinet's continuous ``z``) makes each particle its own group."""
        ...

    def predict(self, inputs: Tensor, index: Any) -> tuple[Tensor, Tensor]:
        """``inputs [N, in]`` with per-particle index -> ``(mean, logvar)``, each ``[N, out]``."""
        ...

    def predict_expectation(self, inputs: Tensor) -> tuple[Tensor, Tensor]:
        """Mean over the index distribution: ``(E_z mu, log E_z var)``, each ``[N, out]``."""
        ...

    def predict_all(self, inputs: Tensor, num_indices: int, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        """``K`` indices at the same inputs: ``(mean, logvar)`` each ``[K, N, out]``.

        For an ensemble ``K = B`` (``num_indices`` is ignored); for an epinet ``K`` index samples
        with the base network computed once. Used by the uncertainty measures.
        """
        ...

    def predict_with_all(self, inputs: Tensor, index: Any, num_indices: int,
                         generator: torch.Generator) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """:meth:`predict` and :meth:`predict_all` at the same inputs in one pass, sharing what
        they have in common (the epistemic bonus needs both at every step):
        ``(mean, logvar)`` each ``[N, out]``, then ``(all_mean, all_logvar)`` each ``[K, N, out]``."""
        ...

    def get_state(self) -> dict[str, Any]:
        """Everything needed to continue training and planning identically (for checkpoints)."""
        ...

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`get_state` dict."""
        ...


def balanced_assignment(num_candidates: int, num_particles: int, num_groups: int,
                        generator: torch.Generator, name: str = "num_groups") -> Tensor:
    """A random balanced assignment of particles to ``num_groups`` G networks (an ensemble's
    members, an epinet ensemble's bases): each candidate's P particles are a random permutation
    of ``[0]*(P/G) + [1]*(P/G) + ...``, so every network serves ``P / G`` particles of every
    candidate -> ``[num_candidates * P]`` int64, candidate-major, on the generator's device.
    ValueError, naming G as ``name``, unless G divides P."""
    if num_particles % num_groups:
        raise ValueError(f"num_particles={num_particles} must be a multiple of {name}={num_groups}")
    keys = torch.rand(num_candidates, num_particles, generator=generator, device=generator.device)
    return (keys.argsort(dim=1) // (num_particles // num_groups)).reshape(-1)
