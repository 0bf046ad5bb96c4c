"""The shared command line of the task launchers (``python -m runs.cartpole`` and siblings):
resolve the flags (:mod:`runs.launch.settings`), run PETS, write the run directory."""
from __future__ import annotations

import os
import shlex
import sys
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from pets_torch.dynamics import DynamicsModel
from pets_torch.loop import Hooks, Streams, TrialResult, check_resumable, run_pets
from runs.argtypes import fail
from runs.launch.launchers import Launcher
from runs.launch.models import build_model, use_cpu_threads
from runs.launch.settings import RunSettings, resolve
from runs.launch.tensorboard_log import TENSORBOARD_DIR, TensorBoardLog
from runs.launch.video_log import VideoRecorder, make_video_recorder
from runs.rundir.atomic import remove_temporaries
from runs.rundir.checkpoint import buffer_size, load_checkpoint, save_checkpoint
from runs.rundir.errors import RunFileError, RunWriteError
from runs.rundir.names import CHECKPOINT, LEARNING_CURVE, TRIALS
from runs.rundir.starts import continue_run, start_beside
from runs.rundir.trials import TrialLog, plot_learning_curve, read_trials


def resolved_settings(launcher: Launcher, argv: Sequence[str]) -> dict:
    """``config.json`` as ``launcher``'s ``argv`` would write it today, without running; bad
    flags exit 2.

    The compare tool checks a finished run against this, so a run made under an older preset
    is not mistaken for one made under the current one."""
    return resolve(launcher, argv).config()


def main(launcher: Launcher, argv: Sequence[str] | None = None,
         on_start: Callable[[Path], None] | None = None, note_unfinished: bool = True) -> Path:
    """Parse ``launcher``'s flags, run PETS, write the run directory; returns its path.

    ``on_start(run_dir)`` runs once the directory exists (the compare tool tags its runs);
    ``note_unfinished``: see :func:`run` (the sweep's workers, which resume runs themselves,
    turn it off)."""
    return run(resolve(launcher, argv), on_start, note_unfinished=note_unfinished)


def run(settings: RunSettings, on_start: Callable[[Path], None] | None = None,
        on_trial: Callable[[TrialResult], None] | None = None,
        note_unfinished: bool = False) -> Path:
    """Run PETS as ``settings`` say, into a fresh run directory or the one it resumes;
    ``on_trial(result)`` sees each trial once it is logged (the Python API yields them).
    ``note_unfinished``: as a fresh run starts, say in one line, before its first trial, which
    unfinished run of the same settings lies under ``--out``, with the command that continues
    it (a launcher's command line typed again, ``make run`` twice); the fresh run goes on.

    A resume writes nothing until every check has passed (checkpoint, model, the rows of
    ``trials.csv`` against the checkpoint), then writes its files together (:func:`_resume`):
    one that cannot go on leaves the run directory as it was."""
    use_threads(settings)
    # the model before the run directory: every call into launch/ comes before rundir/'s
    streams = Streams.from_seed(settings.seed, settings.device)
    model = build_model(settings.model, settings.task, settings.model_config, streams,
                        settings.device)
    checkpoint = _load_checkpoint(settings) if settings.resume is not None else None
    if checkpoint is not None and int(checkpoint["trial"]) >= settings.preset.trials:
        done = int(checkpoint["trial"])
        if done > settings.preset.trials:  # only --trials asks for fewer than the run has
            fail(settings.launcher.prog, f"--trials {settings.preset.trials}: {settings.resume} "
                 f"has {done} finished trials; pass more to continue it")
        return _already_finished(settings, done)
    if checkpoint is not None:
        _check_checkpoint_model(settings, model, checkpoint)
    run_dir, log = _open_run_dir(settings, checkpoint, note_unfinished)
    if on_start is not None:
        on_start(run_dir)
    _run_trials(settings, run_dir, checkpoint, log, on_trial, streams, model)
    _plot(settings, run_dir)
    _print_outcome(run_dir)
    return run_dir


def _say_unfinished(settings: RunSettings, found: list[tuple[Path, int]]) -> None:
    """One line on stderr naming the unfinished run of ``settings`` under ``--out`` that is
    furthest along, of those ``found`` (:func:`runs.rundir.starts.unfinished_runs`), with the
    command that continues it; nothing where there is none."""
    if not found:
        return
    (run_dir, done), others = found[0], len(found) - 1
    more = f" (and {others} more)" if others else ""
    print(f"note: {run_dir} holds an unfinished run of these settings ({done} of "
          f"{settings.preset.trials} trials){more}; a new one starts beside it; to continue "
          f"that one instead: {resume_command(settings.launcher.prog, run_dir)}", file=sys.stderr)


def use_threads(settings: RunSettings) -> None:
    """Give torch, and a JAX model's XLA where asked, the run's CPU threads."""
    use_cpu_threads(settings.threads, settings.one_core)


def _check_finished_rows(settings: RunSettings, run_dir: Path, trial: int) -> None:
    """Exit 2 in one line where a finished run's ``trials.csv`` is damaged (a row cut short, a
    trial repeated or missing, a return not finite) or lacks rows of the checkpoint's trials,
    rather than call it finished."""
    try:
        rows = read_trials(run_dir / TRIALS)
    except RunFileError as err:
        fail(settings.launcher.prog, str(err))
    if not rows or int(rows[-1]["trial"]) != trial:
        held = f"trials 0-{rows[-1]['trial']}" if rows else "no trial"
        fail(settings.launcher.prog, f"{run_dir / TRIALS}: holds {held}, but {CHECKPOINT} is "
             f"after trial {trial}")


def _already_finished(settings: RunSettings, checkpoint_trial: int) -> Path:
    """Say that the run ``settings`` resume has all its trials; its code.json, trials.csv and
    checkpoint stay as they are. The learning curve is drawn only where it is missing (the run
    was stopped while drawing it)."""
    run_dir = settings.resume
    assert run_dir is not None  # a checkpoint is only loaded to resume
    _check_finished_rows(settings, run_dir, int(checkpoint_trial))
    print(f"{settings.launcher.prog}: --resume {run_dir}: already finished "
          f"({settings.preset.trials} of {settings.preset.trials} trials); nothing to run "
          f"(--trials N continues it to N trials)", file=sys.stderr)
    if not (run_dir / LEARNING_CURVE).exists():
        _plot(settings, run_dir)
        remove_temporaries(run_dir)
    _print_outcome(run_dir)
    return run_dir


def _open_run_dir(settings: RunSettings, checkpoint: dict[str, Any] | None,
                  note_unfinished: bool = False) -> tuple[Path, TrialLog]:
    """The run directory, made for a fresh run, with this start noted in its ``code.json``, and
    its trial log; the planning dtype's fallback is told here, after the checks that end a run
    in one line, and with ``note_unfinished`` an unfinished run of the same settings beside a
    fresh one (:func:`run`)."""
    if settings.resume is None:
        run_dir, log, beside = _new_run(settings)
        if note_unfinished:
            _say_unfinished(settings, beside)
    else:
        run_dir, log = settings.resume, _resume(settings, checkpoint)
    if settings.dtype_fallback:
        print(f"note: planning in float32, not the preset's bfloat16: {settings.device} has no "
              "bfloat16 matmuls in hardware; pass --dtype bfloat16 to plan in bfloat16 anyway "
              "(emulated, many times slower)", file=sys.stderr)
    return run_dir, log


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
                log: TrialLog, on_trial: Callable[[TrialResult], None] | None, streams: Streams,
                model: DynamicsModel) -> None:
    """The PETS loop of ``model`` with its logs, from the start or after ``checkpoint``'s
    trial; Ctrl-C ends the command with code 130 and the line that resumes it, a file that
    cannot be written with code 2 and that line."""
    prog = settings.launcher.prog
    after = None if checkpoint is None else checkpoint["trial"]
    bar = _progress(settings, after)
    # a run started over in its directory drops the steps an earlier start logged
    purge_after = after if after is not None or settings.resume is None else -1
    try:
        tb = (TensorBoardLog(run_dir, purge_after, settings.config()) if settings.tensorboard
              else None)
    except OSError as err:
        fail(prog, f"{run_dir / TENSORBOARD_DIR}: cannot write it ({err.strerror or err})")
    video = make_video_recorder(run_dir, settings.record_video, settings.task)
    hooks = _hooks(settings, run_dir, log, bar, tb, video)
    if on_trial is not None:
        hooks = _also_reporting(hooks, on_trial)
    try:
        run_pets(settings.task, model, settings.preset.planner, settings.preset.trials, streams,
                 settings.device,
                 hooks=hooks,
                 eval_every=settings.eval_every, resume=checkpoint)
    except KeyboardInterrupt:
        bar.close()
        print(f"interrupted; finished trials are in {run_dir / TRIALS}; continue with: "
              f"{resume_command(prog, run_dir)}", file=sys.stderr)
        try:
            plot_learning_curve(run_dir, settings.run_name)
        except RunFileError:  # the line above says what matters; the plot is redrawn later
            pass
        raise SystemExit(130) from None
    except RunWriteError as err:  # each file is whole: the run is intact up to its checkpoint
        bar.close()
        fail(prog, f"{err}; continue the run from its last checkpoint with: "
             f"{resume_command(prog, run_dir)}")
    finally:
        if video is not None:
            video.close()  # drops the video of an unfinished trial
        if tb is not None:
            tb.close()
    bar.close()


def _plot(settings: RunSettings, run_dir: Path) -> None:
    """``learning_curve.png`` of the finished run; a file that cannot be written is one line."""
    try:
        plot_learning_curve(run_dir, settings.run_name)
    except RunWriteError as err:
        fail(settings.launcher.prog, f"{err}; the run's trials are all kept (--resume "
             f"{run_dir} draws it)")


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


def _new_run(settings: RunSettings) -> tuple[Path, TrialLog, list[tuple[Path, int]]]:
    """A fresh run directory with the command line, the resolved settings, the code and an
    empty trial log in it, written together; its trial log, and the unfinished runs of the
    same settings beside it (:func:`runs.rundir.starts.start_beside`)."""
    out = settings.out
    try:
        return start_beside(out, settings.run_name, settings.config(), settings.argv,
                            settings.model_config.planning_dtype)
    except RunWriteError as err:
        fail(settings.launcher.prog, f"--out {out}: cannot write a run directory there "
             f"({err.path.name}: {err.reason})")
    except OSError as err:  # unwritable, a file in the way, a disk full: one line, not a traceback
        fail(settings.launcher.prog,
             f"--out {out}: cannot write a run directory there ({err.strerror or err})")


def _resume(settings: RunSettings, checkpoint: dict[str, Any] | None) -> TrialLog:
    """Set the run directory ``settings`` resume up to go on after ``checkpoint``'s trial (None:
    it has none yet, and starts over), and return its trial log
    (:func:`runs.rundir.starts.continue_run`): rows of ``trials.csv`` that disagree with the
    checkpoint, or files that cannot be written, end the command in one line, and a resume that
    cannot write its files leaves every file as it was."""
    run_dir = settings.resume
    assert run_dir is not None  # only called for a run that resumes
    prog = settings.launcher.prog
    after = None if checkpoint is None else int(checkpoint["trial"])
    try:
        log, notes = continue_run(run_dir, after,
                                  None if checkpoint is None else buffer_size(checkpoint),
                                  settings.config(), settings.argv,
                                  settings.model_config.planning_dtype)
    except RunWriteError as err:
        unchanged = "" if err.changed else "; nothing was changed"
        fail(prog, f"--resume {run_dir}: cannot write {err.path.name} ({err.reason}){unchanged}")
    except RunFileError as err:
        fail(prog, f"--resume {run_dir}: {err}")
    if after is None:
        notes.append(f"note: --resume {run_dir}: no {CHECKPOINT} yet (stopped before trial 0 "
                     "ended); starting the run over")
    for line in notes:
        print(line, file=sys.stderr)
    return log


def _load_checkpoint(settings: RunSettings) -> dict[str, Any] | None:
    """The checkpoint of the run ``settings`` resume, loaded without running anything in it;
    None when it has none yet (killed before trial 0 ended). Exit 2 when it holds anything
    else, is damaged, or this version cannot continue it."""
    assert settings.resume is not None  # only called for a run that resumes
    path = settings.resume / CHECKPOINT
    if not path.exists():
        return None
    try:
        checkpoint = load_checkpoint(path)
        check_resumable(checkpoint)
        trial = checkpoint["trial"]
        if type(trial) is not int or trial < 0:  # it says which rows of trials.csv are real
            raise RunFileError(f"{path}: not a checkpoint (its trial is {trial!r}, not a trial "
                               "number)")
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


def as_typed(prog: str) -> str:
    """``prog`` (``python -m runs.cartpole``) with ``python`` replaced by the absolute path of
    the interpreter that runs it, shell-quoted (``/home/me/pets/.venv/bin/python``), so that a
    command printed for the user runs as printed, outside the virtual environment and from any
    directory too."""
    if not prog.startswith("python "):
        return prog
    return shlex.quote(os.path.abspath(sys.executable)) + prog[len("python"):]


def resume_command(prog: str, run_dir: Path) -> str:
    """The command that continues ``run_dir``, runnable as printed from any directory: the
    interpreter (:func:`as_typed`) and the run directory absolute, each shell-quoted."""
    return f"{as_typed(prog)} --resume {shlex.quote(str(run_dir.absolute()))}"
