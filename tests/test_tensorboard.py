"""TensorBoard log: scalars per trial read back from the event files, resume without duplicates."""
from __future__ import annotations

import time
from pathlib import Path

import pytest

from pets_torch.loop import TrialResult
from runs.launch.tensorboard_log import SCALARS, TENSORBOARD_DIR, TensorBoardLog, trial_scalars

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


def _expected(trials: list[TrialResult]) -> dict[str, list[tuple[int, float]]]:
    out: dict[str, list[tuple[int, float]]] = {}
    for r in trials:
        for tag, value in trial_scalars(r).items():
            out.setdefault(tag, []).append((r.trial, value))
    return out


def test_scalars_and_steps_read_back_exactly(tmp_path: Path) -> None:
    trials = [_trial(t) for t in range(4)]
    log = TensorBoardLog(tmp_path, config={"task": "cartpole", "seed": 0})
    for r in trials:
        log(r)
    log.close()
    got = _read(tmp_path)
    assert got == _expected(trials)
    assert set(got) == set(SCALARS)
    assert got["return/episode"] == [(0, -5.25), (1, 10.0), (2, 20.0), (3, 30.0)]
    assert got["model/train_loss"] == [(1, 0.5), (2, 1.0), (3, 1.5)]  # none for trial 0
    assert got["return/eval"] == [(2, 40.0)]  # only where an evaluation episode ran
    assert got["time/plan_ms_per_step"] == [(1, 101.0), (2, 102.0), (3, 103.0)]
    assert got["model/logvar_bound_gap"] == [(1, 5.0), (2, 6.0), (3, 7.0)]
    assert got["model/share_at_logvar_bound"] == [(1, 0.125), (2, 0.25), (3, 0.375)]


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
    got = _read(tmp_path)
    assert got == _expected([_trial(0), _trial(1), _trial(2), *redone])
    assert got["return/episode"] == [(0, -5.25), (1, 10.0), (2, 20.0), (3, 35.0), (4, 45.0)]
