"""TensorBoard scalars per trial, written into the run directory (``RUN_DIR/tensorboard``).

One TensorBoard run per run directory, the trial number as the step, so
``tensorboard --logdir results`` shows every run side by side while they go.
"""
from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pets_torch.loop import TrialResult

TENSORBOARD_DIR = "tensorboard"
"""The events folder inside a run directory."""

SCALARS: dict[str, Callable[[TrialResult], float | None]] = {
    "return/episode": lambda r: r.ret,
    "return/eval": lambda r: r.eval_return,
    "model/train_loss": lambda r: r.model_loss,
    "model/holdout_mse": lambda r: r.holdout_mse,
    "model/heldout_nll": lambda r: r.heldout_nll,
    "uncertainty/epistemic": lambda r: r.epistemic,
    "uncertainty/aleatoric": lambda r: r.aleatoric,
    "model/logvar_bound_gap": lambda r: r.bound_gap,
    "model/share_at_logvar_bound": lambda r: r.at_bound,
    "value/fit_mse": lambda r: r.value_mse,
    "exploration/region_share": lambda r: r.region_share,
    "time/plan_ms_per_step": lambda r: r.plan_ms_per_step,
    "time/train_s": lambda r: r.train_s,
    "time/episode_s": lambda r: r.episode_s,
    "data/env_steps": lambda r: r.env_steps,
}
"""Tag -> value of one trial; a value of None (e.g. no model loss for trial 0) is not written."""


def trial_scalars(result: TrialResult) -> dict[str, float]:
    """The scalars of one trial that have a value, by tag."""
    values = {tag: get(result) for tag, get in SCALARS.items()}
    return {tag: float(v) for tag, v in values.items() if v is not None}


class TensorBoardLog:
    """Writes each finished trial's scalars at step ``trial`` and flushes at once.

    ``resume_after=k`` continues a run whose trials up to k are checkpointed: the writer's
    ``purge_step=k + 1`` makes TensorBoard drop the steps after k that an earlier process wrote
    past its last checkpoint, so a resumed run shows each trial once (``-1``: a run started
    over, every step dropped). ``config`` (the resolved settings) is written as text once, on
    a fresh run or one started over.
    """

    def __init__(self, run_dir: Path, resume_after: int | None = None,
                 config: dict[str, Any] | None = None) -> None:
        from torch.utils.tensorboard import SummaryWriter  # needs the tensorboard package

        self.log_dir = Path(run_dir) / TENSORBOARD_DIR
        purge = None if resume_after is None else resume_after + 1
        self.writer = SummaryWriter(log_dir=str(self.log_dir), purge_step=purge)
        if config is not None and (resume_after is None or resume_after < 0):
            text = json.dumps(config, indent=2, default=str)
            # Markdown: indented by four spaces it shows as a code block.
            self.writer.add_text("config", "\n".join("    " + line for line in text.splitlines()), 0)
            self.writer.flush()

    def __call__(self, result: TrialResult) -> None:
        for tag, value in trial_scalars(result).items():
            self.writer.add_scalar(tag, value, result.trial)
        self.writer.flush()  # a live TensorBoard sees the trial now, not after flush_secs

    def close(self) -> None:
        """Flush and close the event file."""
        self.writer.close()
