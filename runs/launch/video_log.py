"""Episode videos during a run: MuJoCo offscreen rendering streamed to MP4.

:func:`make_video_recorder` gives a :class:`VideoRecorder` (or None, after one line saying what
is missing) to pass as ``run_pets``'s ``Hooks.frame_hook``; it streams every N-th trial's frames
to ``RUN_DIR/video_trialTTT.mp4`` through imageio-ffmpeg's own ffmpeg. Replays of a saved model
are :mod:`runs.video`'s.

MuJoCo renders offscreen through EGL or OSMesa, chosen with ``MUJOCO_GL``. PyOpenGL fixes its
platform at its first import, so a backend that fails in this process cannot be swapped for
another: :func:`gl_backend` probes each in a subprocess and :func:`use_gl` then selects the one
that works before anything here renders.
"""
from __future__ import annotations

import functools
import importlib.util
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import imageio.v2 as imageio
import numpy as np
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from pets_torch.tasks.task import Task

GL_BACKENDS = ("egl", "osmesa")
"""Headless backends tried in this order when ``MUJOCO_GL`` is not set."""

NO_GL_MESSAGE = ("video off: no OpenGL backend for MuJoCo; install libegl1 (MUJOCO_GL=egl) or "
                 "libosmesa6 (MUJOCO_GL=osmesa)")

_PROBE = """
import mujoco
model = mujoco.MjModel.from_xml_string(
    '<mujoco><worldbody><light pos="0 0 2"/><geom size="0.2"/></worldbody></mujoco>')
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
renderer = mujoco.Renderer(model, 16, 16)
renderer.update_scene(data)
pixels = renderer.render()
renderer.close()
print("rendered" if pixels.any() else "blank")
"""


def _gl_env(backend: str) -> dict[str, str]:
    """The environment variables that make MuJoCo (and PyOpenGL under it) use ``backend``."""
    env = {"MUJOCO_GL": backend}
    if backend in GL_BACKENDS:  # mujoco.egl / mujoco.osmesa refuse any other PyOpenGL platform
        env["PYOPENGL_PLATFORM"] = backend
    return env


def _renders_with(backend: str, timeout_s: float = 60.0) -> bool:
    """Whether a tiny MuJoCo scene renders non-blank with ``backend``, in a fresh interpreter."""
    try:
        out = subprocess.run([sys.executable, "-c", _PROBE], env={**os.environ, **_gl_env(backend)},
                             capture_output=True, text=True, timeout=timeout_s)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return out.returncode == 0 and out.stdout.strip() == "rendered"


@functools.cache
def gl_backend() -> str | None:
    """The MuJoCo GL backend that renders here: ``MUJOCO_GL`` if set (and working), else the
    first of egl, osmesa that works; None when none does."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    for backend in (chosen,) if chosen else GL_BACKENDS:
        if _renders_with(backend):
            return backend
    return None


def use_gl(backend: str) -> None:
    """Select ``backend`` for this process; call before the first render.

    Without ``MUJOCO_GL``, gymnasium would try glfw first, whose failed import can leave PyOpenGL
    on a platform EGL and OSMesa cannot use."""
    os.environ.update(_gl_env(backend))


def is_mujoco_env(env: Any) -> bool:
    """Whether a (wrapped) gymnasium env renders with MuJoCo."""
    return isinstance(env.unwrapped, MujocoEnv)


def video_unavailable(task: Task) -> str | None:
    """One line saying why ``task``'s episodes cannot be rendered here, or None (then the GL
    backend is selected). MuJoCo tasks need an OpenGL backend; gymnasium's classic-control
    tasks (mountain car) draw with pygame."""
    env = task.make_env()
    try:
        mujoco_based = is_mujoco_env(env)
    finally:
        env.close()
    if mujoco_based:
        backend = gl_backend()
        if backend is None:
            return NO_GL_MESSAGE
        use_gl(backend)
        return None
    if importlib.util.find_spec("pygame") is None:
        return (f"video off: {task.env_id} draws its frames with pygame; install it "
                '(pip install -e ".[video]", or pip install pygame)')
    return None


def frame_fps(env: Any, default: int = 30) -> int:
    """Frames per second of an env's real time (its ``render_fps``)."""
    return int(env.metadata.get("render_fps") or default)


def video_path(run_dir: Path, trial: int) -> Path:
    """Where trial ``trial``'s video goes."""
    return Path(run_dir) / f"video_trial{trial:03d}.mp4"


def mp4_writer(path: Path, fps: int):
    """An imageio writer streaming H.264 frames to ``path`` (ffmpeg from imageio-ffmpeg)."""
    # yuv420p plays everywhere and needs even sides only (mountain car's 600 x 400 would be
    # resized, with a warning, under imageio's default multiple of 16).
    return imageio.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                              pixelformat="yuv420p", macro_block_size=2)


class VideoRecorder:
    """Records the episodes of trials ``every``, ``2 * every``, ... to ``video_trialTTT.mp4``.

    The instance is ``Hooks.frame_hook`` of ``run_pets``: called with a trial number, it returns the
    per-step callable that renders the env and streams the frame to ffmpeg (frames are not kept
    in memory), or None for trials it skips. ``finish(trial)`` (from the trial callback, so the
    video is in place before the trial's checkpoint; else when the hook is asked for the next
    trial) closes the file and moves it into place; until then it is ``*.part.mp4``, so a
    killed run never leaves a truncated video under the final name, and a resumed run records
    the trial again.
    A rendering error prints one line and turns recording off: a video never stops a run.
    """

    def __init__(self, run_dir: Path, every: int, fps: int | None = None) -> None:
        self.run_dir, self.every, self.fps = Path(run_dir), every, fps
        self.enabled = every > 0
        self.written: list[Path] = []
        self._trial: int | None = None
        self._writer: Any = None  # an imageio writer once the first frame is in

    def wants(self, trial: int) -> bool:
        """Whether trial ``trial``'s episode is recorded (the random rollout, trial 0, is not)."""
        return self.enabled and trial > 0 and trial % self.every == 0

    def __call__(self, trial: int) -> Callable[[Any], None] | None:
        if self._trial is not None:  # the loop moved on, so that episode is complete
            self.finish(self._trial)
        if not self.wants(trial):
            return None
        self._trial = trial
        return self._frame

    def _part_path(self, trial: int) -> Path:
        return video_path(self.run_dir, trial).with_suffix(".part.mp4")

    def _frame(self, env: Any) -> None:
        if not self.enabled or self._trial is None:
            return
        try:
            frame = env.render()
            if self._writer is None:
                self._writer = mp4_writer(self._part_path(self._trial),
                                          self.fps or frame_fps(env))
            self._writer.append_data(np.asarray(frame))
        except Exception as err:  # noqa: BLE001 (any failure: drop the video, keep the run)
            self.disable(f"video off: rendering failed ({type(err).__name__}: {err})")

    def finish(self, trial: int) -> Path | None:
        """Close trial ``trial``'s video; returns its path (None if it was not recorded)."""
        if trial != self._trial:
            return None
        writer, self._writer, self._trial = self._writer, None, None
        if writer is None:  # no frame came (an empty episode, or rendering failed)
            return None
        writer.close()
        out = video_path(self.run_dir, trial)
        os.replace(self._part_path(trial), out)
        self.written.append(out)
        return out

    def disable(self, message: str) -> None:
        """Stop recording, saying why in one line on stderr."""
        if self.enabled:
            print(message, file=sys.stderr)
        self.enabled = False
        self._discard()

    def _discard(self) -> None:
        writer, trial, self._writer, self._trial = self._writer, self._trial, None, None
        if writer is not None:
            try:
                writer.close()
            except Exception:  # noqa: BLE001 (a broken ffmpeg pipe: the part file goes anyway)
                pass
            assert trial is not None  # a writer is only opened for a trial
            self._part_path(trial).unlink(missing_ok=True)

    def close(self) -> None:
        """Drop a video still being written (an interrupted trial)."""
        self._discard()


def make_video_recorder(run_dir: Path, every: int, task: Task) -> VideoRecorder | None:
    """``VideoRecorder(run_dir, every)`` if ``task`` can be rendered here; else None, after one
    line on stderr saying what to install. ``every`` = 0: None, silently."""
    if every <= 0:
        return None
    reason = video_unavailable(task)
    if reason is not None:
        print(reason, file=sys.stderr)
        return None
    return VideoRecorder(run_dir, every)
