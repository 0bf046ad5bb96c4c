"""TensorBoard log: scalars per trial read back from the event files, resume without duplicates."""
from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import pytest

from pets_torch.loop import TrialResult
from runs.launch.tensorboard_log import SCALARS, TENSORBOARD_DIR, TensorBoardLog

event_accumulator = pytest.importorskip(
    "tensorboard.backend.event_processing.event_accumulator",
    reason="the tensorboard package is not installed",
)


def _trial(t: int, offset: float = 0.0) -> TrialResult:
    """A trial with distinct, float32-exact values per field (0.25 steps)."""
    if t == 0:  # the random rollout: no model yet
        return TrialResult(0, 200, -5.25 + offset, None, None, 0.0, None, 1.5)
    base = t + offset
    return TrialResult(
        trial=t, env_steps=200 * (t + 1), ret=10.0 * base, model_loss=0.5 * base,
        holdout_mse=0.25 * base, train_s=2.0 * base, plan_ms_per_step=100.0 + base,
        episode_s=30.0 + base, aleatoric=0.125 * base, epistemic=0.0625 * base,
        heldout_nll=-1.0 * base, eval_return=20.0 * base if t % 2 == 0 else None,
        bound_gap=4.0 + base, at_bound=0.125 * t,
    )


def _read(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    acc = event_accumulator.EventAccumulator(str(run_dir / TENSORBOARD_DIR),
                                             size_guidance={event_accumulator.SCALARS: 0})
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


FOUR_TRIALS = {
    "return/episode": [(0, -5.25), (1, 10.0), (2, 20.0), (3, 30.0)],
    "return/eval": [(2, 40.0)],  # only where an evaluation episode ran
    "model/train_loss": [(1, 0.5), (2, 1.0), (3, 1.5)],  # none for trial 0
    "model/holdout_mse": [(1, 0.25), (2, 0.5), (3, 0.75)],
    "model/heldout_nll": [(1, -1.0), (2, -2.0), (3, -3.0)],
    "uncertainty/epistemic": [(1, 0.0625), (2, 0.125), (3, 0.1875)],
    "uncertainty/aleatoric": [(1, 0.125), (2, 0.25), (3, 0.375)],
    "model/logvar_bound_gap": [(1, 5.0), (2, 6.0), (3, 7.0)],
    "model/share_at_logvar_bound": [(1, 0.125), (2, 0.25), (3, 0.375)],
    "time/plan_ms_per_step": [(1, 101.0), (2, 102.0), (3, 103.0)],
    "time/train_s": [(0, 0.0), (1, 2.0), (2, 4.0), (3, 6.0)],
    "time/episode_s": [(0, 1.5), (1, 31.0), (2, 32.0), (3, 33.0)],
    "data/env_steps": [(0, 200.0), (1, 400.0), (2, 600.0), (3, 800.0)],
}
"""What ``_trial(0)`` to ``_trial(3)`` log, tag by tag."""


def test_scalars_and_steps_read_back_exactly(tmp_path: Path) -> None:
    trials = [_trial(t) for t in range(4)]
    log = TensorBoardLog(tmp_path, config={"task": "cartpole", "seed": 0})
    for r in trials:
        log(r)
    log.close()
    got = _read(tmp_path)
    assert got == FOUR_TRIALS
    # no trial here has a terminal value or a task region: those two tags are not written
    assert set(got) == set(SCALARS) - {"value/fit_mse", "exploration/region_share"}


def test_the_value_fit_and_the_region_share_are_written_where_a_trial_has_them(tmp_path: Path
                                                                              ) -> None:
    log = TensorBoardLog(tmp_path)
    log(replace(_trial(0), region_share=0.125))
    log(replace(_trial(1), value_mse=2.5, region_share=0.375))
    log.close()
    got = _read(tmp_path)
    assert got["exploration/region_share"] == [(0, 0.125), (1, 0.375)]
    assert got["value/fit_mse"] == [(1, 2.5)]


def test_each_trial_is_visible_before_close(tmp_path: Path) -> None:
    log = TensorBoardLog(tmp_path)
    log(_trial(0))
    log(_trial(1))
    assert _read(tmp_path)["return/episode"] == [(0, -5.25), (1, 10.0)]
    log.close()


def test_config_is_written_once_as_text(tmp_path: Path) -> None:
    TensorBoardLog(tmp_path, config={"task": "cartpole"}).close()
    TensorBoardLog(tmp_path, resume_after=0, config={"task": "cartpole"}).close()
    acc = event_accumulator.EventAccumulator(str(tmp_path / TENSORBOARD_DIR))
    acc.Reload()
    (tensor,) = acc.Tensors("config/text_summary")
    assert b'"task": "cartpole"' in tensor.tensor_proto.string_val[0]


def test_resume_drops_trials_after_the_checkpoint(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    # The first process logged trials 0-3 but its last checkpoint was trial 2 (killed before
    # saving trial 3's); the resumed one redoes 3 (different values) and goes on to 4.
    first = TensorBoardLog(tmp_path)
    for t in range(4):
        first(_trial(t))
    first.close()
    # TensorBoard reads event files in name order, and names start with the creation second;
    # a real resume is a later process, so move the clock on rather than rely on the
    # per-process counter that follows in the name.
    now = time.time
    monkeypatch.setattr(time, "time", lambda: now() + 10.0)
    resumed = TensorBoardLog(tmp_path, resume_after=2)
    redone = [_trial(3, offset=0.5), _trial(4, offset=0.5)]
    for r in redone:
        resumed(r)
    resumed.close()
    assert _read(tmp_path) == {  # trials 0-2 as first logged, 3 and 4 from the resumed process
        "return/episode": [(0, -5.25), (1, 10.0), (2, 20.0), (3, 35.0), (4, 45.0)],
        "return/eval": [(2, 40.0), (4, 90.0)],
        "model/train_loss": [(1, 0.5), (2, 1.0), (3, 1.75), (4, 2.25)],
        "model/holdout_mse": [(1, 0.25), (2, 0.5), (3, 0.875), (4, 1.125)],
        "model/heldout_nll": [(1, -1.0), (2, -2.0), (3, -3.5), (4, -4.5)],
        "uncertainty/epistemic": [(1, 0.0625), (2, 0.125), (3, 0.21875), (4, 0.28125)],
        "uncertainty/aleatoric": [(1, 0.125), (2, 0.25), (3, 0.4375), (4, 0.5625)],
        "model/logvar_bound_gap": [(1, 5.0), (2, 6.0), (3, 7.5), (4, 8.5)],
        "model/share_at_logvar_bound": [(1, 0.125), (2, 0.25), (3, 0.375), (4, 0.5)],
        "time/plan_ms_per_step": [(1, 101.0), (2, 102.0), (3, 103.5), (4, 104.5)],
        "time/train_s": [(0, 0.0), (1, 2.0), (2, 4.0), (3, 7.0), (4, 9.0)],
        "time/episode_s": [(0, 1.5), (1, 31.0), (2, 32.0), (3, 33.5), (4, 34.5)],
        "data/env_steps": [(0, 200.0), (1, 400.0), (2, 600.0), (3, 800.0), (4, 1000.0)],
    }
