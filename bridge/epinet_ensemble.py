"""``EpinetEnsemble``: several JAX epinets, each with its own base network, mixed as an ensemble.

One epinet's indices share one base network, so its mean is that network's and its aleatoric
variance that network's head; a PETS ensemble averages B networks of each. This model is both:
B independent :class:`~bridge.epinet_dynamics.EpinetDynamics` (own initial weights and prior,
each fitted on its own bootstrap of the data, as PETS's members are), and the epistemic index
is the pair ``(base b, z)``: a particle keeps its base and its ``z`` (TS-infinity) or redraws
both (TS1). It costs B times one epinet's training and planning, as the ensemble costs B
networks. ``EpinetConfig.num_bases`` selects it (:func:`runs.launch.models.MODELS`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import jax
import torch
from torch import Tensor

from bridge.epinet_dynamics import EpinetDynamics, check_saved_config
from epinet_jax import EpinetConfig
from pets_torch.dynamics import FitReport, balanced_assignment


@dataclass(frozen=True)
class BasesIndex:
    """Per particle: its base network and its epinet index."""

    bases: Tensor
    """``[N]`` int64 base ids in ``0..B-1``."""
    z: Tensor
    """``[N, index_dim]`` float32 epinet indices ``z ~ N(0, I)``."""
    counts: tuple[int, ...] | None = None
    """Rows per base when the rows are sorted by base (set by :meth:`EpinetEnsemble.group`,
    once per plan), so :meth:`EpinetEnsemble.predict` slices without a per-step host sync;
    ``None``: any order, rows gathered per base."""


class EpinetEnsemble:
    """B epinets as one :class:`~pets_torch.dynamics.DynamicsModel` with index ``(b, z)``."""

    def __init__(self, in_dim: int, out_dim: int, config: EpinetConfig,
                 seed: int = 0, device: torch.device | str = "cpu"):
        """``config.num_bases`` epinets of ``config``'s settings, their initial weights from
        ``seed`` split once per base."""
        if config.num_bases < 2:
            raise ValueError(f"num_bases={config.num_bases}: an EpinetEnsemble needs >= 2 "
                             "(one base is EpinetDynamics)")
        self.in_dim, self.out_dim, self.config = in_dim, out_dim, config
        self.device = torch.device(device)
        one = dataclasses.replace(config, num_bases=1)
        keys = jax.random.split(jax.random.PRNGKey(seed), config.num_bases)
        self.bases = [EpinetDynamics(in_dim, out_dim, one, key, device) for key in keys]

    @property
    def num_bases(self) -> int:
        return len(self.bases)

    @property
    def index_dim(self) -> int:
        """Size of one epinet index vector ``z``."""
        return self.config.index_dim

    def fit(self, inputs: Tensor, targets: Tensor, generator: torch.Generator) -> FitReport:
        """Each base on its own bootstrap of ``inputs [M, in]``, ``targets [M, out]`` (rows
        drawn with replacement, as PETS's members), parameters carried over."""
        reports = []
        for base in self.bases:
            rows = torch.randint(inputs.shape[0], (inputs.shape[0],), generator=generator,
                                 device=generator.device).to(inputs.device)
            reports.append(base.fit(inputs[rows], targets[rows], generator))
        mses = [r.holdout_mse for r in reports if r.holdout_mse is not None]
        return FitReport(train_loss=sum(r.train_loss for r in reports) / len(reports),
                         holdout_mse=sum(mses) / len(mses) if mses else None,
                         epochs=max(r.epochs for r in reports),
                         seconds=sum(r.seconds for r in reports),
                         steps=max(r.steps for r in reports))

    def sample_index(self, num_candidates: int, num_particles: int,
                     generator: torch.Generator) -> BasesIndex:
        """Each candidate's P particles split evenly over the bases by the ensemble's balanced
        assignment (:func:`pets_torch.dynamics.balanced_assignment`), each with a fresh ``z``."""
        bases = balanced_assignment(num_candidates, num_particles, self.num_bases, generator,
                                    "num_bases")
        return BasesIndex(bases.to(self.device),
                          self.bases[0].sample_index(num_candidates, num_particles, generator))

    def group(self, index: BasesIndex) -> tuple[Tensor, BasesIndex]:
        """Rows sorted by base (stable), so that :meth:`predict` calls each base on one slice."""
        order = torch.argsort(index.bases, stable=True)
        counts = torch.bincount(index.bases, minlength=self.num_bases).tolist()
        return order, BasesIndex(index.bases[order], index.z[order], tuple(counts))

    def index_groups(self, index: BasesIndex, num_candidates: int,
                     num_particles: int) -> tuple[Tensor, int]:
        """The particles' bases ``[N]`` (candidate-major, as drawn), and ``B``: the bases play
        the ensemble's members, and a group's mean return averages its ``P / B`` draws of ``z``
        (no two particles share a ``z``)."""
        return index.bases, self.num_bases

    def predict(self, inputs: Tensor, index: BasesIndex) -> tuple[Tensor, Tensor]:
        """``inputs [N, in]``, ``index`` -> ``(mean, logvar)`` ``[N, out]``: row n from base
        ``index.bases[n]`` at ``index.z[n]``."""
        if index.bases.shape != (inputs.shape[0],):
            raise ValueError(f"index must hold N={inputs.shape[0]} bases, got "
                             f"{tuple(index.bases.shape)}")
        if index.counts is not None:
            parts = [base.predict(x, z) for base, x, z in zip(
                self.bases, inputs.split(index.counts), index.z.split(index.counts))
                if x.shape[0]]
            return torch.cat([m for m, _ in parts]), torch.cat([lv for _, lv in parts])
        out_mean = inputs.new_empty(inputs.shape[0], self.out_dim)
        out_logvar = torch.empty_like(out_mean)
        for b, base in enumerate(self.bases):
            rows = (index.bases == b).nonzero().squeeze(1)
            if rows.numel():
                out_mean[rows], out_logvar[rows] = base.predict(inputs[rows], index.z[rows])
        return out_mean, out_logvar

    def predict_expectation(self, inputs: Tensor) -> tuple[Tensor, Tensor]:
        """Mixture moments over the bases' ``z = 0`` predictions, as the ensemble's over its
        members: ``(mean_b mu_b, log mean_b var_b)``, each ``[N, out]``."""
        mean, logvar = zip(*(base.predict_expectation(inputs) for base in self.bases))
        return (torch.stack(mean).mean(0),
                torch.logsumexp(torch.stack(logvar), 0) - math.log(self.num_bases))

    def predict_all(self, inputs: Tensor, num_indices: int, generator: torch.Generator
                    ) -> tuple[Tensor, Tensor]:
        """``max(1, num_indices // B)`` index samples of every base, base-major:
        ``(mean, logvar)`` each ``[B * max(1, num_indices // B), N, out]``."""
        per = max(1, num_indices // self.num_bases)
        mean, logvar = zip(*(base.predict_all(inputs, per, generator) for base in self.bases))
        return torch.cat(mean), torch.cat(logvar)

    def predict_with_all(self, inputs: Tensor, index: BasesIndex, num_indices: int,
                         generator: torch.Generator) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """:meth:`predict` then :meth:`predict_all` at the same inputs (two passes)."""
        return (*self.predict(inputs, index), *self.predict_all(inputs, num_indices, generator))

    def logvar_bounds(self) -> tuple[Tensor, Tensor]:
        """Every base's learned soft bounds, ``(max_logvar [B, out], min_logvar [B, out])``."""
        max_lv, min_lv = zip(*(base.logvar_bounds() for base in self.bases))
        return torch.stack(max_lv), torch.stack(min_lv)

    def planning_mlps(self) -> list[tuple[int, tuple[int, ...], str]]:
        """One base's MLPs (:meth:`EpinetDynamics.planning_mlps`), each B times."""
        return [(self.num_bases * groups, sizes, dtype)
                for groups, sizes, dtype in self.bases[0].planning_mlps()]

    def get_state(self) -> dict[str, Any]:
        """The config and every base's :meth:`EpinetDynamics.get_state`."""
        return {"config": dataclasses.asdict(self.config),
                "bases": [base.get_state() for base in self.bases]}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state` of a model of the same config but for its planning dtype
        (:func:`check_saved_config`); ValueError otherwise."""
        check_saved_config(state["config"], self.config)
        for base, base_state in zip(self.bases, state["bases"], strict=True):
            base.set_state(base_state)
