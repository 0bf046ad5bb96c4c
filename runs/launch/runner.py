"""The shared command line of the task launchers (``python -m runs.cartpole`` and siblings):
resolve the flags (:mod:`runs.launch.settings`), run PETS, write the run directory."""
from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Sequence

import torch

from pets_torch.dynamics import DynamicsModel
from pets_torch.loop import Hooks, Streams, TrialResult, check_resumable, run_pets
from runs.argtypes import CleanParser
from runs.launch.flags import launcher_parser
from runs.launch.launchers import Launcher
from runs.launch.models import MODELS, default_threads, keep_xla_to_one_thread
from runs.launch.owners import launcher_for
from runs.launch.presets import make_model
from runs.launch.settings import RunSettings, fail, resolve, resolve_task_and_preset
from runs.launch.tensorboard_log import TensorBoardLog
from runs.launch.video_log import VideoRecorder, make_video_recorder
from runs.rundir import (
    ARGV,
    CHECKPOINT,
    CODE_JSON,
    CONFIG,
    TRIALS,
    RunFileError,
    TrialLog,
    load_checkpoint,
    new_run_dir,
    note_code,
    plot_learning_curve,
    read_argv,
    read_config,
    read_trials,
    save_checkpoint,
    write_config,
)

# The registry's and the resolver's names too: the sweep, video and bench tools import them here.
__all__ = ["CHECKPOINT", "MODELS", "CleanParser", "build_parser", "default_threads", "main",
           "make_model", "resolve_task_and_preset", "resolved_settings", "run", "use_threads"]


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
    launcher = Launcher(prog, envs, default_env)
    _check_resume_launcher(launcher, argv)
    return run(resolve(launcher, argv), on_start)


def _check_resume_launcher(launcher: Launcher, argv: Sequence[str] | None) -> None:
    """Exit 2 naming the right command when ``--resume`` is given a run of a task this
    launcher does not run: resolving its flags here would only report a setting that
    differs, and suggest a fresh run."""
    given = list(sys.argv[1:] if argv is None else argv)
    args = launcher_parser(launcher).parse_args(given)  # a bad flag: its one line, as resolve's
    if args.resume is None:
        return
    try:
        task = read_config(args.resume / CONFIG)["task"]
    except RunFileError:
        return  # resolve reports what is wrong with the directory
    if task in launcher.envs:
        return
    try:
        owner = launcher_for(task).prog
    except ValueError as err:
        fail(launcher.prog, f"--resume {args.resume}: {err}")
    fail(launcher.prog, f"--resume {args.resume}: a run of {task}, which {launcher.prog} does "
         f"not run; continue it with {owner} --resume {args.resume}")


def run(settings: RunSettings, on_start: Callable[[Path], None] | None = None,
        on_trial: Callable[[TrialResult], None] | None = None) -> Path:
    """Run PETS as ``settings`` say, into a fresh run directory or the one it resumes;
    ``on_trial(result)`` sees each trial once it is logged (the Python API yields them)."""
    use_threads(settings)
    checkpoint = _load_checkpoint(settings) if settings.resume is not None else None
    if checkpoint is not None and int(checkpoint["trial"]) >= settings.preset.trials:
        done = int(checkpoint["trial"])
        if done > settings.preset.trials:  # only --trials asks for fewer than the run has
            fail(settings.launcher.prog, f"--trials {settings.preset.trials}: {settings.resume} "
                 f"has {done} finished trials; pass more to continue it")
        return _already_finished(settings)
    streams = Streams.from_seed(settings.seed, settings.device)
    model = make_model(settings.model, settings.task, settings.preset, streams, settings.device)
    if checkpoint is not None:
        _check_checkpoint_model(settings, model, checkpoint)
    run_dir = _open_run_dir(settings, checkpoint)
    if on_start is not None:
        on_start(run_dir)
    _run_trials(settings, run_dir, checkpoint, on_trial, streams, model)
    plot_learning_curve(run_dir, settings.run_name)
    _print_outcome(run_dir)
    return run_dir


def use_threads(settings: RunSettings) -> None:
    """Give torch, and a JAX model's XLA where asked, the run's CPU threads."""
    if settings.threads is not None:
        torch.set_num_threads(settings.threads)
    if settings.one_core:
        keep_xla_to_one_thread()


def _already_finished(settings: RunSettings) -> Path:
    """Say that the run ``settings`` resume has all its trials; its code.json, trials.csv and
    checkpoint stay as they are."""
    assert settings.resume is not None  # a checkpoint is only loaded to resume
    print(f"{settings.launcher.prog}: --resume {settings.resume}: already finished "
          f"({settings.preset.trials} of {settings.preset.trials} trials); nothing to run "
          f"(--trials N continues it to N trials)", file=sys.stderr)
    _print_outcome(settings.resume)
    return settings.resume


def _open_run_dir(settings: RunSettings, checkpoint: dict[str, Any] | None) -> Path:
    """The run directory, made for a fresh run, with this start noted in its ``code.json``;
    the planning dtype's fallback is told here, after the checks that end a run in one line."""
    run_dir = settings.resume if settings.resume is not None else _new_run(settings)
    planned_before = None
    if settings.resume is not None:
        planned_before = read_config(run_dir / CONFIG).get("model_config", {}).get(
            "planning_dtype")
        _note_more_trials(settings)
    if settings.dtype_fallback:
        print(f"note: planning in float32, not the preset's bfloat16: {settings.device} has no "
              "bfloat16 matmuls in hardware; pass --dtype bfloat16 to plan in bfloat16 anyway "
              "(emulated, many times slower)", file=sys.stderr)
    try:
        note_code(run_dir, None if checkpoint is None else int(checkpoint["trial"]),
                  planning_dtype=settings.model_config.planning_dtype,
                  planned_before=planned_before)
    except OSError as err:  # provenance is not worth stopping a run for
        print(f"note: could not write {run_dir / CODE_JSON} ({err.strerror or err})", file=sys.stderr)
    except RunFileError as err:  # a damaged code.json: left as it is, the run goes on
        print(f"note: did not add this resume to {CODE_JSON}: {err}", file=sys.stderr)
    return run_dir


def _check_checkpoint_model(settings: RunSettings, model: DynamicsModel,
                            checkpoint: dict[str, Any]) -> None:
    """Exit 2 in one line, before the run directory is touched, when ``model`` (built as the
    run's settings say) cannot take the checkpoint's model state: an old checkpoint whose
    bounds had crossed, or one of another configuration. The loop restores it again."""
    assert settings.resume is not None  # only called for a run that resumes
    try:
        model.set_state(checkpoint["model"])
    except (ValueError, KeyError, RuntimeError) as err:
        fail(settings.launcher.prog, f"--resume {settings.resume}: its checkpoint's model does "
             f"not load into the model its settings make: {err}")


def _run_trials(settings: RunSettings, run_dir: Path, checkpoint: dict[str, Any] | None,
                on_trial: Callable[[TrialResult], None] | None, streams: Streams,
                model: DynamicsModel) -> None:
    """The PETS loop of ``model`` with its logs, from the start or after ``checkpoint``'s
    trial; Ctrl-C ends the command with code 130 and the line that resumes it."""
    after = None if checkpoint is None else checkpoint["trial"]
    bar = _progress(settings, after)
    tb = TensorBoardLog(run_dir, after, settings.config()) if settings.tensorboard else None
    video = make_video_recorder(run_dir, settings.record_video, settings.task)
    hooks = _hooks(settings, run_dir, TrialLog(run_dir, after), bar, tb, video)
    if on_trial is not None:
        hooks = _also_reporting(hooks, on_trial)
    try:
        run_pets(settings.task, model, settings.preset.planner, settings.preset.trials, streams,
                 settings.device,
                 hooks=hooks,
                 eval_every=settings.eval_every, resume=checkpoint)
    except KeyboardInterrupt:
        bar.close()
        print(f"interrupted; finished trials are in {run_dir / 'trials.csv'}; continue with: "
              f"{settings.launcher.prog} --resume {run_dir}", file=sys.stderr)
        plot_learning_curve(run_dir, settings.run_name)
        raise SystemExit(130)
    finally:
        if video is not None:
            video.close()  # drops the video of an unfinished trial
        if tb is not None:
            tb.close()
    bar.close()


def _also_reporting(hooks: Hooks, on_trial: Callable[[TrialResult], None]) -> Hooks:
    """``hooks`` that hand each trial to ``on_trial`` once they have logged it."""
    logged = hooks.on_trial
    assert logged is not None  # _hooks always logs each trial

    def log_then_report(r: TrialResult) -> None:
        logged(r)
        on_trial(r)

    return replace(hooks, on_trial=log_then_report)


def outcome(run_dir: Path) -> str:
    """``best return 179.0 (trial 12), last 175.3 (trial 15)``: the MPC trials of a run's
    ``trials.csv`` (trial 0, random actions, left out); empty before its first MPC trial."""
    rows = [r for r in read_trials(run_dir / TRIALS) if int(r["trial"]) > 0]
    if not rows:
        return ""
    best = max(rows, key=lambda r: float(r["return"]))
    return (f"best return {float(best['return']):.1f} (trial {best['trial']}), "
            f"last {float(rows[-1]['return']):.1f} (trial {rows[-1]['trial']})")


def _print_outcome(run_dir: Path) -> None:
    """The returns, then ``results: RUN_DIR``: scripts take the run directory from the last
    line, so it stays alone there."""
    line = outcome(run_dir)
    if line:
        print(line)
    print(f"results: {run_dir}")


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


def _note_more_trials(settings: RunSettings) -> None:
    """A resumed run continued with ``--trials N`` or ``--dtype D``: its ``config.json`` and
    ``argv.json`` say N and D, so that a later plain ``--resume`` goes on alike (config first: a
    plain resume of a run cut between the two writes is refused in one line, and the same
    flags mend it)."""
    assert settings.resume is not None
    run_dir = settings.resume
    if read_argv(run_dir / ARGV) == list(settings.argv):
        return
    try:
        write_config(run_dir, settings.config())
        (run_dir / ARGV).write_text(json.dumps(list(settings.argv)))
    except OSError as err:
        fail(settings.launcher.prog,
             f"--resume {run_dir}: cannot write its {CONFIG} and {ARGV} ({err.strerror or err})")


def _load_checkpoint(settings: RunSettings) -> dict[str, Any]:
    """The checkpoint of the run ``settings`` resume, loaded without running anything in it;
    exit 2 when it holds anything else, is damaged, or this version cannot continue it."""
    assert settings.resume is not None  # only called for a run that resumes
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
