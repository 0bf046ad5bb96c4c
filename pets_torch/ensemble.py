"""The probabilistic ensemble of PETS (Chua et al. 2018): B Gaussian MLPs computed together."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from pets_torch.dynamics import FitReport, balanced_assignment
from pets_torch.normalizer import Normalizer


@dataclass(frozen=True)
class EnsembleConfig:
    """Hyperparameters of :class:`ProbabilisticEnsemble` (defaults: PETS cartpole, docs/design.md sections 3.2-3.3)."""

    num_members: int = 5
    """B, the number of bootstrapped members."""
    hidden: tuple[int, ...] = (500, 500, 500)
    """Hidden layer widths of each member."""
    weight_decays: tuple[float, ...] = (1e-4, 2.5e-4, 2.5e-4, 5e-4)
    """Per-layer L2 coefficient, ``wd * sum(W^2) / 2``; one per hidden layer plus the output."""
    learning_rate: float = 1e-3
    """Adam step size."""
    epochs: int = 5
    """Passes over the (bootstrapped) data per :meth:`fit` call."""
    batch_size: int = 32
    """Minibatch size per member."""
    holdout_fraction: float = 0.0
    """Share of data held out for early stopping; 0 disables it (the paper's setting)."""
    patience: int = 5
    """Epochs without holdout improvement before stopping (only with holdout)."""
    max_train_steps: int | None = None
    """Cap on the gradient steps (minibatches per member) of one :meth:`fit` call; ``None``
    runs all ``epochs``. Without it a fit costs epochs x data and grows every trial."""
    max_logvar_init: float = 0.5
    """Initial soft upper bound of the log-variance."""
    min_logvar_init: float = -10.0
    """Initial soft lower bound of the log-variance."""
    min_logvar_gap: float = 0.0
    """Least distance kept between the bounds, ``max = min + min_logvar_gap + softplus(gap)``
    (the same setting as :attr:`epinet_jax.EpinetConfig.min_logvar_gap`)."""
    logvar_bound_penalty: float = 0.002
    """Per-network coefficient ``c`` of the bound penalty: the loss, a sum of the B members'
    NLLs, adds ``B c (sum(max_logvar) - sum(min_logvar))``, so each member feels ``c`` (PETS's
    0.01 on the sum at B = 5), the same as one epinet with
    :attr:`epinet_jax.EpinetConfig.logvar_bound_penalty`."""
    planning_dtype: str = "float32"
    """dtype of the network passes when planning: ``float32`` or ``bfloat16`` (about 4x the matmul
    throughput on CPUs with AMX and on GPUs; the state, noise and rewards stay float32). Training
    is always float32."""

    def __post_init__(self) -> None:
        if self.planning_dtype not in ("float32", "bfloat16"):
            raise ValueError(f"planning_dtype '{self.planning_dtype}' is not one of float32, bfloat16")
        if self.max_train_steps is not None and self.max_train_steps < 1:
            raise ValueError(f"max_train_steps={self.max_train_steps} must be >= 1 or None")
        if not 0.0 <= self.holdout_fraction < 1.0:
            raise ValueError(f"holdout_fraction={self.holdout_fraction} must be in [0, 1)")
        if not 0.0 <= self.min_logvar_gap < self.max_logvar_init - self.min_logvar_init:
            raise ValueError(f"min_logvar_gap={self.min_logvar_gap} must be in [0, max_logvar_init"
                             f" - min_logvar_init = {self.max_logvar_init - self.min_logvar_init})")
        if len(self.weight_decays) != len(self.hidden) + 1:
            raise ValueError(
                f"weight_decays has {len(self.weight_decays)} entries; need {len(self.hidden) + 1} "
                "(one per hidden layer plus the output layer)"
            )


class EnsembleIndex:
    """Member id per particle, plus the permutation that groups particles by member.

    ``members [N]`` with every member used exactly N/B times; ``order`` sorts particles by member
    so one batched matmul serves all members, ``inverse`` undoes it. Both are ``None`` when the
    rows are already member-major (:meth:`ProbabilisticEnsemble.group`), so :meth:`predict`
    needs no gather and no scatter.
    """

    def __init__(self, members: Tensor, num_members: int) -> None:
        self.members = members
        self.per_member = members.numel() // num_members
        grouped = bool((members.view(num_members, -1)
                        == torch.arange(num_members, device=members.device)[:, None]).all())
        self.order: Tensor | None = None if grouped else torch.argsort(members, stable=True)
        self.inverse: Tensor | None = None
        if self.order is not None:  # the permutation's inverse by a scatter, not a second sort
            rows = torch.arange(members.numel(), device=members.device)
            self.inverse = torch.empty_like(self.order).index_copy_(0, self.order, rows)


SCRATCH_SHAPES = 8
"""Pass shapes whose hidden-layer outputs an ensemble keeps for reuse (iCEM's shrinking
population makes up to one per iteration)."""


def holdout_size(num_rows: int, fraction: float) -> int:
    """Rows held out of ``num_rows`` for early stopping: ``round(fraction * M)``, at least one
    and at most ``M - 1`` when ``fraction > 0`` (the rule :func:`epinet_jax.train.split_holdout`
    follows too)."""
    if fraction <= 0 or num_rows < 2:
        return 0
    return min(max(int(round(fraction * num_rows)), 1), num_rows - 1)


def inverse_softplus(y: float | Tensor) -> Tensor:
    """``x`` with ``softplus(x) = y`` for ``y > 0`` (exact in float64, then float32)."""
    y64 = torch.as_tensor(y, dtype=torch.float64)
    return (y64 + torch.log(-torch.expm1(-y64))).float()


def _truncated_normal_(w: Tensor, std: float, generator: torch.Generator) -> None:
    nn.init.trunc_normal_(w, std=std, a=-2 * std, b=2 * std, generator=generator)


class ProbabilisticEnsemble(nn.Module):
    """B Gaussian MLPs with swish, bounded log-variance, evaluated as batched matmuls.

    A :class:`~pets_torch.dynamics.DynamicsModel` whose epistemic index is the member id.
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        config: EnsembleConfig = EnsembleConfig(),
        generator: torch.Generator | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__()
        self.in_dim, self.out_dim, self.config = in_dim, out_dim, config
        gen = generator if generator is not None else torch.Generator().manual_seed(0)
        b = config.num_members
        sizes = [in_dim, *config.hidden, 2 * out_dim]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            w = torch.empty(b, fan_in, fan_out)
            _truncated_normal_(w, 1.0 / (2.0 * math.sqrt(fan_in)), gen)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.zeros(b, 1, fan_out)))
        # The upper bound is the lower one plus a softplus gap, so the two cannot cross: once
        # crossed, PETS's bounds pin every log-variance at the lower one whatever the input.
        # (Declared in the order of the old max_logvar, min_logvar pair: an older checkpoint's
        # optimiser state then lines up.)
        self.raw_logvar_gap = nn.Parameter(torch.full(
            (1, 1, out_dim), float(inverse_softplus(config.max_logvar_init - config.min_logvar_init
                                                    - config.min_logvar_gap))))
        self.min_logvar = nn.Parameter(torch.full((1, 1, out_dim), config.min_logvar_init))
        self.to(device)
        self.normalizer = Normalizer(in_dim, device)
        self.optimizer = torch.optim.Adam(self.parameters(), lr=config.learning_rate)
        self._planning_dtype = getattr(torch, config.planning_dtype)
        self._infer_cache: tuple[list[Tensor], list[Tensor]] | None = None
        self._scratch: dict[tuple[int, int, torch.device], list[Tensor]] = {}

    @property
    def device(self) -> torch.device:
        return self.min_logvar.device

    @property
    def max_logvar(self) -> Tensor:
        """The soft upper bound ``min_logvar + min_logvar_gap + softplus(raw_logvar_gap)``,
        ``[1, 1, out]``."""
        return self.min_logvar + self.config.min_logvar_gap + F.softplus(self.raw_logvar_gap)

    def logvar_bounds(self) -> tuple[Tensor, Tensor]:
        """The learned soft bounds ``(max_logvar [out], min_logvar [out])``, detached."""
        return self.max_logvar.detach().reshape(-1), self.min_logvar.detach().reshape(-1)

    @property
    def num_members(self) -> int:
        return self.config.num_members

    def planning_mlps(self) -> list[tuple[int, tuple[int, ...], str]]:
        """The MLPs one planning pass runs, as ``(groups, sizes, dtype)``: one, its
        ``num_members`` members batched, sizes ``(in, *hidden, 2 out)``, in
        ``config.planning_dtype`` (what a benchmark sizes its matmul bound by)."""
        sizes = (self.in_dim, *(w.shape[-1] for w in self.weights))
        return [(self.num_members, sizes, self.config.planning_dtype)]

    # -- forward ---------------------------------------------------------------------------------
    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """``x [B, n, in]`` (member-major, normalised inside) -> ``(mean, logvar)`` ``[B, n, out]``."""
        return self._head(self._mlp(self.normalizer(x), list(self.weights), list(self.biases)))

    @staticmethod
    def _mlp(h: Tensor, weights: list[Tensor], biases: list[Tensor],
             scratch: list[Tensor] | None = None) -> Tensor:
        """The swish MLP on ``h [B, n, in]``. With ``scratch`` (one ``[B, n, width]`` tensor per
        hidden layer) the hidden layers write into it and swish runs in place: the same values,
        without two fresh activations per layer (no autograd: planning only)."""
        last = len(weights) - 1
        for i, (w, b) in enumerate(zip(weights, biases)):
            if scratch is not None and i < last:
                h = F.silu(torch.baddbmm(b, h, w, out=scratch[i]), inplace=True)
                continue
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = F.silu(h)
        return h

    def _scratch_for(self, batch: int, rows: int) -> list[Tensor]:
        """Hidden-layer outputs reused by every planning pass of ``[batch, rows]`` (a plan makes
        one or a few such shapes): on a CPU, writing each layer into fresh memory costs more
        than the swish on it once a layer's output reaches a few hundred kB
        (docs/benchmarks.md)."""
        key = (batch, rows, self.device)
        if key not in self._scratch:
            if len(self._scratch) >= SCRATCH_SHAPES:  # oldest first: shapes seen once go
                self._scratch.pop(next(iter(self._scratch)))
            with torch.inference_mode(False):  # usable inside and outside inference mode
                self._scratch[key] = [
                    torch.empty(batch, rows, w.shape[-1], dtype=self._planning_dtype, device=self.device)
                    for w in self.weights[:-1]]
        return self._scratch[key]

    def _head(self, h: Tensor) -> tuple[Tensor, Tensor]:
        mean, raw = h[..., : self.out_dim], h[..., self.out_dim :]
        max_logvar = self.max_logvar
        logvar = max_logvar - F.softplus(max_logvar - raw)
        logvar = self.min_logvar + F.softplus(logvar - self.min_logvar)
        return mean, logvar

    @torch.no_grad()
    def _infer(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Planning-time forward in ``planning_dtype``, raw ``x [B, n, in]``.

        The weights are cast once per fit. In float32 the input standardisation is folded into
        the first layer (``W / std``, ``b - (mean / std) W``) so the hot path skips two
        elementwise passes. In bfloat16 the inputs are standardised in float32 first and the
        weights cast as trained: a folded first layer rounds ``x`` at its raw scale, so the
        error grows with each input's ``|mean| / std`` (pusher's object coordinates: 141 and
        48; docs/benchmarks.md, "bfloat16 and the input normaliser").
        """
        fold = self._planning_dtype == torch.float32
        if self._infer_cache is None:
            ws, bs = list(self.weights), list(self.biases)
            if fold:
                ws[0] = self.weights[0] / self.normalizer.std[:, None]
                bs[0] = self.biases[0] - ((self.normalizer.mean / self.normalizer.std)
                                          @ self.weights[0]).unsqueeze(1)
            self._infer_cache = (
                [w.detach().to(self._planning_dtype) for w in ws],
                [b.detach().to(self._planning_dtype) for b in bs],
            )
        if not fold:
            x = self.normalizer(x)
        h = self._mlp(x.to(self._planning_dtype), *self._infer_cache, self._scratch_for(*x.shape[:2]))
        return self._head(h.float())

    # -- DynamicsModel ---------------------------------------------------------------------------
    def sample_index(
        self, num_candidates: int, num_particles: int, generator: torch.Generator
    ) -> EnsembleIndex:
        """A random balanced member assignment (:func:`pets_torch.dynamics.balanced_assignment`):
        every member serves P/B particles of every candidate."""
        members = balanced_assignment(num_candidates, num_particles, self.num_members, generator,
                                      "num_members")
        return EnsembleIndex(members.to(self.device), self.num_members)

    def group(self, index: EnsembleIndex) -> tuple[Tensor | None, EnsembleIndex]:
        """The row order that puts particles member-major, and the index in that order: rows
        ``order`` of any ``[N, ...]`` tensor then go to :meth:`predict` with no gather or scatter
        (the planner orders its particles once per plan under TS-infinity)."""
        if index.order is None:
            return None, index
        return index.order, EnsembleIndex(index.members[index.order], self.num_members)

    def index_groups(self, index: EnsembleIndex, num_candidates: int,
                     num_particles: int) -> tuple[Tensor, int]:
        """The particles' members ``[N]`` (candidate-major, as drawn), and ``B``: the particles
        of a member share its network for the whole plan under TS-infinity."""
        return index.members, self.num_members

    def predict(self, inputs: Tensor, index: EnsembleIndex) -> tuple[Tensor, Tensor]:
        """``inputs [N, in]``, member per row -> ``(mean, logvar)`` each ``[N, out]``."""
        rows = inputs if index.order is None else inputs[index.order]
        mean, logvar = self._infer(rows.view(self.num_members, index.per_member, -1))
        mean, logvar = mean.reshape(-1, self.out_dim), logvar.reshape(-1, self.out_dim)
        if index.inverse is None:
            return mean, logvar
        return mean[index.inverse], logvar[index.inverse]

    def predict_all(
        self, inputs: Tensor, num_indices: int | None = None, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """Every member at the same inputs: ``inputs [N, in]`` -> ``[B, N, out]`` each."""
        return self._infer(inputs.unsqueeze(0).expand(self.num_members, -1, -1))

    def predict_with_all(
        self, inputs: Tensor, index: EnsembleIndex, num_indices: int | None = None,
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Every member at every input, ``[B, N, out]`` each, and from them each row's own
        member's ``(mean, logvar)`` ``[N, out]`` (no second pass for the particles)."""
        all_mean, all_logvar = self.predict_all(inputs)
        rows = torch.arange(inputs.shape[0], device=inputs.device)
        return (all_mean[index.members, rows], all_logvar[index.members, rows],
                all_mean, all_logvar)

    def predict_expectation(self, inputs: Tensor) -> tuple[Tensor, Tensor]:
        """Mixture moments over members: ``(mean_b mu_b, log mean_b var_b)``, each ``[N, out]``."""
        mean, logvar = self.predict_all(inputs)
        return mean.mean(0), torch.logsumexp(logvar, 0) - math.log(self.num_members)

    # -- training --------------------------------------------------------------------------------
    def _loss(self, x: Tensor, y: Tensor) -> Tensor:
        """Gaussian NLL (up to constants) summed over members, plus weight decay and bound penalty."""
        mean, logvar = self.forward(x)
        nll = ((mean - y) ** 2 * torch.exp(-logvar) + logvar).mean(dim=(1, 2)).sum()
        decay = sum(wd * 0.5 * (w**2).sum() for wd, w in zip(self.config.weight_decays, self.weights))
        # sum(max) - sum(min) is the summed gap; B x the per-network coefficient, as the NLL
        # is B members' sum.
        bounds = (self.num_members * self.config.logvar_bound_penalty
                  * F.softplus(self.raw_logvar_gap).sum())
        return nll + decay + bounds

    @torch.no_grad()
    def _mse(self, x: Tensor, y: Tensor) -> float:
        """Holdout error of the live float32 parameters (the planning cache is stale mid-fit)."""
        mean, _ = self.forward(x.unsqueeze(0).expand(self.num_members, -1, -1))
        return float(((mean - y) ** 2).mean())

    def fit(self, inputs: Tensor, targets: Tensor, generator: torch.Generator) -> FitReport:
        """Train on all data: ``inputs [M, in]``, ``targets [M, out]``.

        Refits the normaliser on the training rows, draws one bootstrap sample per member, runs
        ``epochs`` epochs of minibatch Adam, at most ``max_train_steps`` steps in all (holdout
        split and early stopping when ``holdout_fraction > 0``).
        """
        start = time.perf_counter()
        self._infer_cache = None
        cfg, b = self.config, self.num_members
        inputs, targets = inputs.to(self.device), targets.to(self.device)
        m = inputs.shape[0]
        dev = generator.device
        n_hold = holdout_size(m, cfg.holdout_fraction)
        perm = torch.randperm(m, generator=generator, device=dev).to(self.device)
        hold_idx, train_idx = perm[:n_hold], perm[n_hold:]
        self.normalizer.fit(inputs[train_idx])
        m_train = train_idx.numel()
        boot = train_idx[torch.randint(m_train, (b, m_train), generator=generator, device=dev).to(self.device)]
        steps_left = cfg.max_train_steps if cfg.max_train_steps is not None else math.inf
        best_mse, best_state, bad_epochs = math.inf, None, 0
        epochs_run, steps, epoch_loss, hold_mse = 0, 0, math.nan, None
        for _ in range(cfg.epochs):
            if steps_left <= 0:
                break
            shuffle = torch.argsort(torch.rand(b, m_train, generator=generator, device=dev), dim=1)
            order = torch.gather(boot, 1, shuffle.to(self.device))
            total, batches = 0.0, 0
            for s in range(0, m_train, cfg.batch_size):
                if steps_left <= 0:
                    break
                idx = order[:, s : s + cfg.batch_size]
                loss = self._loss(inputs[idx], targets[idx])
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                total += float(loss.detach())
                batches += 1
                steps_left -= 1
            steps += batches
            epochs_run += 1
            epoch_loss = total / max(batches, 1) / b
            if n_hold:
                hold_mse = self._mse(inputs[hold_idx], targets[hold_idx])
                if hold_mse < best_mse - 1e-9:
                    best_mse, bad_epochs = hold_mse, 0
                    best_state = {k: v.detach().clone() for k, v in self.state_dict().items()}
                else:
                    bad_epochs += 1
                    if bad_epochs >= cfg.patience:
                        break
        if best_state is not None:
            self.load_state_dict(best_state)
            hold_mse = best_mse
        return FitReport(epoch_loss, hold_mse, epochs_run, time.perf_counter() - start, steps)

    def subset(self, num_members: int) -> ProbabilisticEnsemble:
        """The first ``num_members`` members as an ensemble of their own: copies of their
        weights, with this one's normaliser and log-variance bounds. Planning with it asks what
        the planner gains from the members' disagreement (``num_members=1``: one model, no
        epistemic spread); ValueError unless ``1 <= num_members <= B``."""
        if not 1 <= num_members <= self.num_members:
            raise ValueError(f"num_members={num_members} must be in 1..{self.num_members}")
        part = ProbabilisticEnsemble(self.in_dim, self.out_dim,
                                     replace(self.config, num_members=num_members),
                                     device=self.device)
        with torch.no_grad():
            for mine, theirs in zip([*part.weights, *part.biases], [*self.weights, *self.biases]):
                mine.copy_(theirs[:num_members])
            part.raw_logvar_gap.copy_(self.raw_logvar_gap)
            part.min_logvar.copy_(self.min_logvar)
        part.normalizer.load_state_dict(self.normalizer.state_dict())
        return part

    # -- checkpointing ---------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Parameters, normaliser and optimiser state (for resuming a run)."""
        return {
            "params": {k: v.detach().clone() for k, v in self.state_dict().items()},
            "normalizer": self.normalizer.state_dict(),
            "optimizer": self.optimizer.state_dict(),
        }

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`; a state whose bounds are ``max_logvar`` and ``min_logvar``
        (before the gap parameterisation) loads with the gap ``max - min``, ValueError where
        they had crossed (such a model's log-variance no longer depends on its input)."""
        self._infer_cache = None
        params = dict(state["params"])
        if "max_logvar" in params:
            gap = params.pop("max_logvar") - params["min_logvar"]
            if bool((gap <= 0).any()):
                raise ValueError(f"the checkpoint's log-variance bounds have crossed on "
                                 f"{int((gap <= 0).sum())} of {gap.numel()} output dimensions")
            params["raw_logvar_gap"] = inverse_softplus(gap)
        self.load_state_dict(params)
        self.normalizer.load_state_dict(state["normalizer"])
        self.optimizer.load_state_dict(state["optimizer"])
