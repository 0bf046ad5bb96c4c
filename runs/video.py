"""``python -m runs.video RUN_DIR --out FILE.gif|FILE.mp4``: replay a run's model on video.

Plans one episode with the model of the run's ``checkpoint.pt`` and renders it (``--trial K``:
with trial K's model, the run's fits replayed up to that trial). Rendering during a run is
:mod:`runs.launch.video_log`'s.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import torch

from pets_torch.buffer import ReplayBuffer
from pets_torch.loop import run_episode
from pets_torch.mpc import MPCPlanner
from pets_torch.tasks.task import Task
from runs.argtypes import (
    ToolParser,
    command,
    finite_float,
    nonnegative_int,
    positive_int,
)
from runs.inspect.run_model import add_model_flags, load_run_model, load_run_value, use_run_threads
from runs.launch.video_log import (
    frame_fps,
    mp4_writer,
    video_unavailable,
)
from runs.rundir.names import CHECKPOINT


def downscale(frame: np.ndarray, factor: int) -> np.ndarray:
    """``frame [H, W, 3]`` shrunk ``factor`` times by averaging blocks (cropping the remainder)."""
    if factor <= 1:
        return frame
    h, w = (frame.shape[0] // factor) * factor, (frame.shape[1] // factor) * factor
    blocks = frame[:h, :w].reshape(h // factor, factor, w // factor, factor, -1)
    return blocks.mean(axis=(1, 3)).round().astype(np.uint8)


def center_crop(frame: np.ndarray, zoom: float) -> np.ndarray:
    """The middle ``1 / zoom`` of ``frame [H, W, 3]`` in each direction (a closer camera)."""
    if zoom <= 1:
        return frame
    h, w = round(frame.shape[0] / zoom), round(frame.shape[1] / zoom)
    top, left = (frame.shape[0] - h) // 2, (frame.shape[1] - w) // 2
    return frame[top:top + h, left:left + w]


def save_frames(frames: Sequence[np.ndarray], out: Path, fps: float) -> Path:
    """Write ``frames`` to ``out``: an endlessly looping GIF or, for ``.mp4``, H.264."""
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".gif":
        imageio.mimsave(out, list(frames), format="GIF", duration=1000.0 / fps, loop=0)
    else:
        with mp4_writer(out, round(fps)) as writer:
            for frame in frames:
                writer.append_data(frame)
    return out


def render_episode(task: Task, policy: Callable[[np.ndarray], np.ndarray], seed: int,
                   steps: int, frame: Callable[[np.ndarray], np.ndarray] = lambda f: f,
                   ) -> tuple[list[np.ndarray], int, float]:
    """One episode of ``policy`` from a reset seeded ``seed``, at most ``steps`` long:
    ``(frames after frame(), frames per second, return)``."""
    env = task.make_env(render_mode="rgb_array")
    env.reset(seed=seed)
    frames: list[np.ndarray] = []
    scratch = ReplayBuffer(task.obs_dim, task.act_dim)
    ret, _ = run_episode(env, policy, scratch, min(steps, task.episode_length),
                         on_frame=lambda e: frames.append(frame(np.asarray(e.render()))))
    fps = frame_fps(env)
    env.close()
    return frames, fps, ret


def replay(run_dir: Path, out: Path, trial: int | None = None, seed: int | None = None,
           scale: int = 2, stride: int = 1, zoom: float = 1.0, steps: int | None = None,
           device: str | None = None, dtype: str = "auto") -> tuple[Path, float]:
    """Plan and render one episode with a run's model; returns ``(out, return)``.

    The model is the checkpoint's (the one that planned the last finished trial) or, with
    ``trial``, trial ``trial``'s, made again by replaying the run's fits up to that trial
    (:func:`~runs.checkpoint.load_run_model`). ``steps`` cuts the episode short; ``zoom`` crops the frames'
    middle, ``scale`` then shrinks them, ``stride`` keeps every k-th one; the model plans in
    ``dtype`` (:func:`~runs.checkpoint.load_run_model`)."""
    settings, model = load_run_model(run_dir, trial, device, dtype=dtype)
    task = settings.task
    reason = video_unavailable(task)
    if reason is not None:
        raise RuntimeError(reason)
    seed = settings.seed if seed is None else seed
    device = device or settings.device
    # planned as the run's training episodes were (the index spread only if theirs too)
    planner = MPCPlanner(task, model, settings.preset.planner.for_training(),
                         torch.Generator(device).manual_seed(seed), device,
                         load_run_value(run_dir, settings, device, trial))
    frames, fps, ret = render_episode(task, planner.act, seed, steps or task.episode_length,
                                      lambda f: downscale(center_crop(f, zoom), scale))
    return save_frames(frames[::stride], out, fps / stride), ret


def main(argv: Sequence[str] | None = None) -> Path:
    """``python -m runs.video RUN_DIR --out FILE``: render one planned episode of a run.
    Errors are one line and exit code 2, as the launchers'."""
    p = ToolParser(
        prog="python -m runs.video",
        description="Plan one episode with a run's model (its checkpoint.pt) and render it to a "
        "GIF or MP4 with MuJoCo's offscreen renderer.")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                   help="a run directory (config.json, argv.json, trials.csv, checkpoint.pt)")
    p.add_out("--out", required=True,
              help="output file; .gif for a looping GIF, .mp4 for H.264 video")
    p.add_argument("--trial", type=positive_int, default=None, metavar="K",
                   help="replay the run's fits up to trial K (>= 1) instead of using the "
                   "checkpoint's model: the agent as it was at trial K")
    p.add_argument("--seed", type=nonnegative_int, default=None,
                   help="seed of the episode's reset and the planner (default: the run's)")
    p.add_argument("--scale", type=positive_int, default=2,
                   help="shrink frames by this factor (default: %(default)s: 480 px -> 240 px)")
    p.add_argument("--stride", type=positive_int, default=1,
                   help="keep every k-th frame, played k times slower per frame so the clip "
                   "keeps real time (default: %(default)s)")
    p.add_argument("--zoom", type=finite_float, default=1.0,
                   help="keep the middle 1/ZOOM of each frame, a closer view (default: %(default)s)")
    p.add_argument("--steps", type=positive_int, default=None,
                   help="stop the episode after this many steps (default: the task's length)")
    p.add_argument("--device", default=None, help="torch device (default: the run's)")
    add_model_flags(p)
    args = p.parse_args(argv)
    if args.zoom < 1:
        p.error(f"--zoom {args.zoom:g} must be >= 1")
    if not (args.run_dir / CHECKPOINT).is_file():
        p.error(f"{args.run_dir}: no {CHECKPOINT} (not a run directory?)")
    use_run_threads(args.threads, args.run_dir)
    try:
        out, ret = replay(args.run_dir, args.out, args.trial, args.seed, args.scale, args.stride,
                          args.zoom, args.steps, args.device, args.dtype)
    except (RuntimeError, ValueError) as err:  # no GL, no such trial
        p.error(str(err))
    print(f"{out}: return {ret:.1f}")
    return out


console = command(main)
"""The console script ``pets-video``: :func:`main`, its return value kept from the exit status."""


if __name__ == "__main__":
    console()
