"""Episode videos: the loop's frame hook, MP4 streaming, GL probing, and MuJoCo rendering.

Tests that render MuJoCo need an OpenGL backend (EGL or OSMesa) and skip without one.
"""
from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import imageio.v2 as imageio
import numpy as np
import pytest
import torch

import runs.launch.video_log as video_log
import runs.video as video
from pets_torch.buffer import ReplayBuffer
from pets_torch.cem import CEMConfig
from pets_torch.ensemble import EnsembleConfig, ProbabilisticEnsemble
from pets_torch.loop import Hooks, Streams, run_episode, run_pets
from pets_torch.mpc import PlannerConfig
from pets_torch.tasks import TASKS, make_task
from pets_torch.tasks.cartpole import cartpole_swingup_task
from runs.launch.video_log import NO_GL_MESSAGE, VideoRecorder, make_video_recorder, video_path
from usage import usage_error

ROOT = Path(__file__).resolve().parents[1]


class PaintEnv:
    """A stand-in env whose frames are solid colours that change every step (no GL needed)."""

    metadata = {"render_fps": 10}

    def __init__(self, fail_render: bool = False) -> None:
        self.t, self.fail_render = 0, fail_render

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
        self.t = 0
        return np.zeros(1), {}

    def step(self, act: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        return np.full(1, self.t, dtype=float), 1.0, False, False, {}

    def render(self) -> np.ndarray:
        if self.fail_render:
            raise RuntimeError("no context")
        return np.full((32, 48, 3), 20 * self.t, dtype=np.uint8)


def _episode(env: Any, steps: int, on_frame: Any) -> float:
    buffer = ReplayBuffer(1, 1)
    ret, _ = run_episode(env, lambda obs: np.zeros(1), buffer, steps, on_frame=on_frame)
    return ret


def _read_video(path: Path) -> np.ndarray:
    return np.stack(imageio.mimread(path, format="FFMPEG", memtest=False))


def test_recorder_takes_every_nth_mpc_trial(tmp_path: Path) -> None:
    recorder = VideoRecorder(tmp_path, every=2)
    assert [t for t in range(7) if recorder.wants(t)] == [2, 4, 6]  # never the random trial 0
    assert recorder(1) is None and recorder(3) is None


def test_frame_hook_streams_reset_and_every_step_to_mp4(tmp_path: Path) -> None:
    recorder = VideoRecorder(tmp_path, every=2)
    assert _episode(PaintEnv(), 5, recorder(2)) == 5.0
    assert not video_path(tmp_path, 2).exists()  # still being written until the trial ends
    out = recorder.finish(2)
    assert out == video_path(tmp_path, 2) == tmp_path / "video_trial002.mp4"
    frames = _read_video(out)
    assert frames.shape[0] == 6  # after the reset and after each of 5 steps
    assert frames.shape[-1] == 3
    # solid frames 0, 20, ..., 100 survive H.264 to within a few levels
    means = frames.reshape(6, -1).mean(axis=1)
    np.testing.assert_allclose(means, 20 * np.arange(6), atol=4)
    assert list(tmp_path.iterdir()) == [out]


def test_next_trial_finishes_the_last_one(tmp_path: Path) -> None:
    recorder = VideoRecorder(tmp_path, every=1)
    _episode(PaintEnv(), 3, recorder(1))
    assert recorder(2) is not None  # no finish(1): the loop has moved on, so trial 1 is done
    assert recorder.written == [video_path(tmp_path, 1)]
    assert _read_video(video_path(tmp_path, 1)).shape[0] == 4
    recorder.close()


def test_unfinished_video_is_dropped(tmp_path: Path) -> None:
    recorder = VideoRecorder(tmp_path, every=1)
    _episode(PaintEnv(), 3, recorder(1))
    recorder.close()  # e.g. Ctrl-C before the trial ended
    assert list(tmp_path.iterdir()) == []


def test_render_failure_turns_video_off_in_one_line(tmp_path: Path, capsys) -> None:
    recorder = VideoRecorder(tmp_path, every=1)
    assert _episode(PaintEnv(fail_render=True), 4, recorder(1)) == 4.0  # the episode goes on
    assert recorder.finish(1) is None and recorder(2) is None
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == ["video off: rendering failed (RuntimeError: no context)"]
    assert list(tmp_path.iterdir()) == []


def test_without_gl_the_run_says_what_to_install(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(video_log, "gl_backend", lambda: None)
    assert make_video_recorder(tmp_path, 5, cartpole_swingup_task()) is None
    assert capsys.readouterr().err == NO_GL_MESSAGE + "\n"
    assert make_video_recorder(tmp_path, 0, cartpole_swingup_task()) is None  # off: silent
    assert capsys.readouterr().err == ""


def test_unknown_backend_does_not_render() -> None:
    assert not video_log._renders_with("no-such-backend")


@pytest.mark.parametrize("name", ["mountain_car", "mountain_car_tv"])
def test_mountain_car_needs_pygame(name: str) -> None:
    reason = video_log.video_unavailable(make_task(name))
    try:
        import pygame  # noqa: F401
    except ImportError:
        assert reason is not None and 'pip install -e ".[video]"' in reason
    else:
        assert reason is None


# --- with an OpenGL backend ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def gl() -> str:
    """The working GL backend, selected for this process; skips the test without one."""
    backend = video_log.gl_backend()
    if backend is None:
        pytest.skip(NO_GL_MESSAGE)
    video_log.use_gl(backend)
    return backend


def _short_cartpole(steps: int):
    return replace(cartpole_swingup_task(), episode_length=steps)


def test_cartpole_episode_renders_to_mp4(tmp_path: Path, gl: str) -> None:
    task = _short_cartpole(10)
    env = task.make_env(render_mode="rgb_array")
    env.reset(seed=0)
    recorder = make_video_recorder(tmp_path, 1, task)
    assert recorder is not None
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(task.obs_dim, task.act_dim)
    run_episode(env, lambda obs: rng.uniform(-3, 3, size=1), buffer, task.episode_length,
                on_frame=recorder(1))
    env.close()
    frames = _read_video(recorder.finish(1))
    assert frames.shape == (11, 480, 480, 3)  # the reset and 10 steps, gymnasium's 480 px
    assert frames.std() > 5  # not blank
    changes = np.abs(np.diff(frames.astype(np.int16), axis=0)).reshape(10, -1).max(axis=1)
    assert (changes > 30).all()  # the cart and pole move in every frame


@pytest.mark.parametrize("name", [n for n in TASKS if not n.startswith("mountain_car")])
def test_every_mujoco_task_renders(name: str, gl: str) -> None:
    env = make_task(name).make_env(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    env.close()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert frame.std() > 5


def test_rendering_leaves_the_simulation_unchanged(gl: str) -> None:
    actions = np.random.default_rng(1).uniform(-3, 3, size=(20, 1))

    def rollout(render_mode: str | None) -> np.ndarray:
        env = _short_cartpole(20).make_env(render_mode=render_mode)
        obs = [env.reset(seed=3)[0]]
        for a in actions:
            obs.append(env.step(a)[0])
            if render_mode:
                env.render()
        env.close()
        return np.stack(obs)

    np.testing.assert_array_equal(rollout(None), rollout("rgb_array"))


def _tiny_run(tmp_path: Path, frame_hook: Any) -> list[float]:
    task = _short_cartpole(8)
    streams = Streams.from_seed(0)
    config = EnsembleConfig(num_members=2, hidden=(16, 16), weight_decays=(1e-4, 1e-4, 1e-4),
                            epochs=1)
    model = ProbabilisticEnsemble(task.model_in_dim, task.model_out_dim, config, streams.init)
    planner = PlannerConfig(horizon=4, num_particles=2, cem=CEMConfig(population=10, elite_fraction=0.2,
                                                                      iterations=2))
    recorder = frame_hook(tmp_path) if frame_hook else None
    hooks = Hooks(on_trial=(lambda r: recorder.finish(r.trial)) if recorder else None,
                  frame_hook=recorder)
    results = run_pets(task, model, planner, 2, streams, hooks=hooks)
    return [r.ret for r in results]


def test_run_pets_records_each_trial_and_returns_do_not_change(tmp_path: Path, gl: str) -> None:
    torch.set_num_threads(1)
    with_video = _tiny_run(tmp_path, lambda d: VideoRecorder(d, every=1))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["video_trial001.mp4",
                                                          "video_trial002.mp4"]
    for t in (1, 2):
        assert _read_video(video_path(tmp_path, t)).shape == (9, 480, 480, 3)
    assert with_video == _tiny_run(tmp_path / "plain", None)


@pytest.mark.slow
def test_replay_of_a_checkpoint_writes_a_gif(tmp_path: Path, gl: str, monkeypatch,
                                             capsys) -> None:
    """The launcher and ``runs.video`` in this process (their ``python -m`` modules only call
    ``main``); ``--threads 1`` is undone after them, so later tests keep this process's."""
    from runs.launch import runner
    from runs.launch.owners import launcher_for

    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))
    threads = torch.get_num_threads()
    launcher = launcher_for("cartpole")
    try:
        run_dir = runner.main(launcher, [
            "--trials", "1", "--episode-length", "12", "--population", "20", "--particles",
            "5", "--horizon", "5", "--epochs", "1", "--no-progress", "--threads", "1",
            "--out", str(tmp_path)])
        for extra in ([], ["--trial", "1"]):
            out = tmp_path / f"replay{len(extra)}.gif"
            capsys.readouterr()
            assert video.main([str(run_dir), "--out", str(out), "--scale", "4", "--stride",
                               "2", "--threads", "1", *extra]) == out
            assert capsys.readouterr().out.startswith(f"{out}: return ")
            frames = imageio.mimread(out)
            assert len(frames) == 7  # 13 frames (reset + 12 steps), every 2nd
            assert frames[0].shape[:2] == (120, 120)
    finally:
        torch.set_num_threads(threads)


def test_replay_of_a_non_run_is_a_clean_error(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "runs.video", str(tmp_path), "--out",
                           str(tmp_path / "x.gif")], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "no checkpoint.pt" in proc.stderr


@pytest.mark.parametrize("flags, message", [
    (["--scale", "0"], "argument --scale: 0 must be >= 1"),
    (["--trial", "0"], "argument --trial: 0 must be >= 1"),
    (["--threads", "-2"], "argument --threads: -2 must be >= 1"),
    (["--zoom", "0.5"], "--zoom 0.5 must be >= 1"),
    (["--zoom", "inf"], "'inf' must be finite"),
])
def test_bad_numbers_are_one_line_naming_the_value(tmp_path: Path, capsys, flags, message) -> None:

    err = usage_error(video.main, [str(tmp_path), "--out", str(tmp_path / "x.gif"), *flags], capsys)
    assert message in err


@pytest.mark.slow
def test_launcher_records_video_and_tensorboard_beside_trials_csv(tmp_path: Path, gl: str) -> None:
    from tensorboard.backend.event_processing import event_accumulator

    from runs.launch import runner
    from runs.launch.owners import launcher_for
    from runs.launch.tensorboard_log import TENSORBOARD_DIR
    from runs.rundir import read_trials

    launcher = launcher_for("cartpole")
    run_dir = runner.main(launcher, [
        "--trials", "2", "--episode-length", "8", "--population", "20", "--particles", "5",
        "--horizon", "4", "--record-video", "2", "--out", str(tmp_path), "--no-progress"])
    assert sorted(p.name for p in run_dir.glob("video_*")) == ["video_trial002.mp4"]
    assert _read_video(run_dir / "video_trial002.mp4").shape[0] == 9  # reset + 8 steps
    acc = event_accumulator.EventAccumulator(str(run_dir / TENSORBOARD_DIR))
    acc.Reload()
    returns = [float(r["return"]) for r in read_trials(run_dir / "trials.csv")]
    logged = [(e.step, e.value) for e in acc.Scalars("return/episode")]
    assert [s for s, _ in logged] == [0, 1, 2]
    assert [v for _, v in logged] == pytest.approx(returns, rel=1e-6)
