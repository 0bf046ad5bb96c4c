"""The shared command line of the task launchers (``python -m runs.cartpole`` and siblings):
resolve the flags (:mod:`runs.settings`), run PETS, write the run directory."""
from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Sequence

import torch

from pets_torch.loop import Hooks, Streams, TrialResult, check_resumable, run_pets
from runs.flags import CleanParser, launcher_parser
from runs.launchers import Launcher
from runs.models import MODELS, default_threads, keep_xla_to_one_thread, make_model
from runs.record import CODE_JSON, note_code
from runs.results import TrialLog, new_run_dir, plot_learning_curve, write_config
from runs.run_files import RunFileError, load_checkpoint, save_checkpoint
from runs.settings import (ARGV, CHECKPOINT, RunSettings, fail, resolve,
                           resolve_task_and_preset)
from runs.tensorboard_log import TensorBoardLog
from runs.video import VideoRecorder, make_video_recorder

# The registry's and the resolver's names too: the sweep, video and bench tools import them here.
__all__ = ["CHECKPOINT", "MODELS", "CleanParser", "build_parser", "default_threads", "main",
           "make_model", "resolve_task_and_preset", "resolved_settings", "run"]


def build_parser(prog: str, envs: dict[str, str], default_env: str) -> CleanParser:
    """The launcher flags; ``envs`` maps task names to one-line descriptions."""
    return launcher_parser(Launcher(prog, envs, default_env))


def resolved_settings(prog: str, envs: dict[str, str], default_env: str,
                      argv: Sequence[str]) -> dict:
    """``config.json`` as ``argv`` would write it today, without running; bad flags exit 2.

    The compare tool checks a finished run against this, so a run made under an older preset
    is not mistaken for one made under the current one."""
    return resolve(Launcher(prog, envs, default_env), argv).config()


def main(prog: str, envs: dict[str, str], default_env: str, argv: Sequence[str] | None = None,
         on_start: Callable[[Path], None] | None = None) -> Path:
    """Parse flags, run PETS, write the run directory; returns its path.

    ``on_start(run_dir)`` runs once the directory exists (the compare tool tags its runs)."""
    return run(resolve(Launcher(prog, envs, default_env), argv), on_start)


def run(settings: RunSettings, on_start: Callable[[Path], None] | None = None,
        on_trial: Callable[[TrialResult], None] | None = None) -> Path:
    """Run PETS as ``settings`` say, into a fresh run directory or the one it resumes;
    ``on_trial(result)`` sees each trial once it is logged (the Python API yields them)."""
    if settings.threads is not None:
        torch.set_num_threads(settings.threads)
    if settings.one_core:
        keep_xla_to_one_thread()
    checkpoint = _load_checkpoint(settings) if settings.resume is not None else None
    run_dir = settings.resume if settings.resume is not None else _new_run(settings)
    if settings.dtype_fallback:  # after the checks above: their errors stay one line
        print(f"note: planning in float32, not the preset's bfloat16: {settings.device} has no "
              "bfloat16 matmuls in hardware (--dtype bfloat16 insists)", file=sys.stderr)
    try:
        note_code(run_dir, None if checkpoint is None else int(checkpoint["trial"]))
    except OSError as err:  # provenance is not worth stopping a run for
        print(f"note: could not write {run_dir / CODE_JSON} ({err.strerror or err})", file=sys.stderr)
    except RunFileError as err:  # a damaged code.json: left as it is, the run goes on
        print(f"note: did not add this resume to {CODE_JSON}: {err}", file=sys.stderr)
    if on_start is not None:
        on_start(run_dir)
    streams = Streams.from_seed(settings.seed, settings.device)
    model = make_model(settings.model, settings.task, settings.preset, streams, settings.device)
    after = None if checkpoint is None else checkpoint["trial"]
    bar = _progress(settings, after)
    tb = TensorBoardLog(run_dir, after, settings.config()) if settings.tensorboard else None
    video = make_video_recorder(run_dir, settings.record_video, settings.task)
    hooks = _hooks(settings, run_dir, TrialLog(run_dir, after), bar, tb, video)
    if on_trial is not None:
        logged = hooks.on_trial
        hooks = replace(hooks, on_trial=lambda r: (logged(r), on_trial(r)))
    try:
        run_pets(settings.task, model, settings.preset.planner, settings.preset.trials, streams,
                 settings.device,
                 hooks=hooks,
                 eval_every=settings.eval_every, resume=checkpoint)
    except KeyboardInterrupt:
        bar.close()
        print(f"interrupted; finished trials are in {run_dir / 'trials.csv'}", file=sys.stderr)
        plot_learning_curve(run_dir, settings.run_name)
        raise SystemExit(130)
    finally:
        if video is not None:
            video.close()  # drops the video of an unfinished trial
        if tb is not None:
            tb.close()
    bar.close()
    plot_learning_curve(run_dir, settings.run_name)
    print(f"results: {run_dir}")
    return run_dir


def _new_run(settings: RunSettings) -> Path:
    """A fresh run directory with the command line and the resolved settings in it."""
    try:
        run_dir = new_run_dir(settings.out, settings.run_name)
        (run_dir / ARGV).write_text(json.dumps(list(settings.argv)))
        write_config(run_dir, settings.config())
    except OSError as err:  # unwritable, a file in the way, a disk full: one line, not a traceback
        fail(settings.launcher.prog,
             f"--out {settings.out}: cannot write a run directory there ({err.strerror or err})")
    return run_dir


def _load_checkpoint(settings: RunSettings) -> dict[str, Any]:
    """The checkpoint of the run ``settings`` resume, loaded without running anything in it;
    exit 2 when it holds anything else, is damaged, or this version cannot continue it."""
    path = settings.resume / CHECKPOINT
    try:
        checkpoint = load_checkpoint(path)
        check_resumable(checkpoint)
    except ValueError as err:  # RunFileError names the file itself
        fail(settings.launcher.prog, str(err) if isinstance(err, RunFileError)
             else f"--resume {settings.resume}: {err}")
    return checkpoint


def _hooks(settings: RunSettings, run_dir: Path, log: TrialLog, bar: Any,
           tb: TensorBoardLog | None = None, video: VideoRecorder | None = None) -> Hooks:
    """Log each trial to ``trials.csv``, TensorBoard and the progress bar, finish its video;
    checkpoint after each."""
    def on_trial(r: TrialResult) -> None:
        log(r)
        if tb is not None:
            tb(r)
        if video is not None:
            video.finish(r.trial)  # in place before the trial's checkpoint
        bar.set_postfix_str(f"trial {r.trial}/{settings.preset.trials} return {r.ret:.1f}")

    return Hooks(on_trial=on_trial, on_step=lambda: bar.update(1),
                 save_checkpoint=lambda state: save_checkpoint(state, run_dir / CHECKPOINT),
                 frame_hook=video)


def _progress(settings: RunSettings, after_trial: int | None) -> Any:
    """A progress bar over the run's env steps, advanced past the trials already done."""
    from tqdm import tqdm

    steps = settings.task.episode_length
    bar = tqdm(total=steps * (settings.preset.trials + 1), unit="step",
               disable=not settings.progress, dynamic_ncols=True)
    if after_trial is not None:
        bar.update(steps * (after_trial + 1))
    return bar
