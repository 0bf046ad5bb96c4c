"""A run directory survives a kill at any instant, and a write that fails.

Every file of a run directory is written by ``runs.rundir.write_files``; its test hook
``PETS_WRITE_FAULT`` kills the process (``kill@N``) or fails a write as a full disk or a failing
device would (``ENOSPC@N``, ``EIO@N``) at the N-th write step, and ``PETS_WRITE_TRACE`` lists the
steps. The fast tier kills the helper at each step of one write and checks what each failure
and each disagreement between ``trials.csv`` and the checkpoint does to a resume; the slow tier
kills tiny runs of both models at their write steps, resumes each, and holds ``trials.csv``
(all but its timing columns) and the final checkpoint to those of an uninterrupted run.
"""
import errno
import json
import os
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from pets_torch.loop import Streams
from runs import rundir
from runs.convert_checkpoint import same
from runs.launch import runner
from runs.launch.launchers import LAUNCHERS
from runs.launch.presets import make_model
from runs.launch.settings import resolve
from runs.rundir import (
    TRIAL_COLUMNS,
    WRITE_FAULT,
    WRITE_TRACE,
    RunFileError,
    RunWriteError,
    atomic,
    load_checkpoint,
    read_trials,
    resumable_trials,
    save_checkpoint,
    write_config,
    write_files,
)
from usage import usage_error

FLAGS = ["--trials", "2", "--episode-length", "10", "--population", "20", "--particles", "5",
         "--horizon", "5", "--no-progress", "--threads", "1", "--seed", "7", "--dtype", "float32"]
"""The runs every test here makes. ``--dtype float32``: one planning dtype on every CPU, and
no note on stderr where ``--dtype auto`` would fall back from bfloat16 (a CPU without its
matmuls), so that a failed write's one line is all the error output there is."""
CMD = [sys.executable, "-m", "runs.cartpole"]
PROG = "python -m runs.cartpole"
LAUNCHER = LAUNCHERS["cartpole"]
TIMING = {"train_s", "plan_ms_per_step", "episode_s", "wall_s"}
"""Columns that measure time, not results; every other column must match exactly."""

WRITES = [
    *[(name, "half") for name in ("config.json", "code.json", "trials.csv", "argv.json")],
    *[(name, "rename") for name in ("config.json", "code.json", "trials.csv", "argv.json")],
    ("argv.json", "dirsync"),
    *[(name, stage) for _trial in range(3) for name in ("trials.csv", "checkpoint.pt")
      for stage in ("half", "rename", "dirsync")],
    *[("learning_curve.png", stage) for stage in ("half", "rename", "dirsync")],
]
"""The write steps of a fresh run of :data:`FLAGS` (trials 0-2), in order: its first files
together (argv.json last), then per trial its row and its checkpoint, then the plot."""


@pytest.fixture(autouse=True)
def _fresh_write_steps(monkeypatch):
    """Count the write steps of each in-process test from 1."""
    monkeypatch.setattr(atomic, "_STEPS", atomic._WriteSteps())
    monkeypatch.delenv(WRITE_FAULT, raising=False)
    monkeypatch.delenv(WRITE_TRACE, raising=False)


def _tmp_files(d: Path) -> list[str]:
    return sorted(p.name for p in d.glob(".*.tmp"))


# --- the helper --------------------------------------------------------------------------------

_GROUP = """
import sys
from pathlib import Path
from runs.rundir import write_files
d = Path(sys.argv[1])
write_files({d / "a.json": b"new a" * 100, d / "b.json": b"new b" * 100})
"""


@pytest.mark.parametrize("step, a_new, b_new", [(1, False, False), (2, False, False),
                                                (3, False, False), (4, True, False),
                                                (5, True, True)])
def test_a_kill_at_each_step_of_a_write_leaves_each_file_old_or_new(tmp_path, step, a_new, b_new):
    """Two files written together: killed while their temporary files fill (steps 1, 2), before
    each rename (3, 4) and before the directory's fsync (5), each is whole, old or new; the two
    change in order, so none is new before both temporary files were complete."""
    (tmp_path / "a.json").write_bytes(b"old a")
    (tmp_path / "b.json").write_bytes(b"old b")
    env = {**os.environ, WRITE_FAULT: f"kill@{step}"}
    proc = subprocess.run([sys.executable, "-c", _GROUP, str(tmp_path)], env=env, timeout=60,
                          capture_output=True, text=True, cwd=rundir.REPO)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert (tmp_path / "a.json").read_bytes() == (b"new a" * 100 if a_new else b"old a")
    assert (tmp_path / "b.json").read_bytes() == (b"new b" * 100 if b_new else b"old b")
    # what the killed writer left in its temporary files (named by its process id)
    left = {p.name.split(".")[1]: p.read_bytes() for p in tmp_path.glob(".*.tmp")}
    expected = {1: {"a": (b"new a" * 100)[:250]},
                2: {"a": b"new a" * 100, "b": (b"new b" * 100)[:250]},
                3: {"a": b"new a" * 100, "b": b"new b" * 100},
                4: {"b": b"new b" * 100},
                5: {}}
    assert left == expected[step]


@pytest.mark.parametrize("step, kind, reason", [(1, "ENOSPC", "No space left on device"),
                                                (2, "EIO", "Input/output error"),
                                                (3, "EIO", "Input/output error")])
def test_a_write_that_fails_changes_nothing(tmp_path, monkeypatch, step, kind, reason):
    """No space while a temporary file fills, an I/O error before the first rename: both files
    as they were, no temporary file left, one line naming the file."""
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_bytes(b"old a")
    b.write_bytes(b"old b")
    monkeypatch.setenv(WRITE_FAULT, f"{kind}@{step}")
    with pytest.raises(RunWriteError) as failed:
        write_files({a: b"new a", b: b"new b"})
    name = "b.json" if step == 2 else "a.json"
    assert str(failed.value) == f"{tmp_path / name}: cannot write it ({reason})"
    assert not failed.value.changed
    assert (a.read_bytes(), b.read_bytes()) == (b"old a", b"old b")
    assert _tmp_files(tmp_path) == []


def test_a_bad_fault_is_refused_before_anything_is_written(tmp_path, monkeypatch):
    monkeypatch.setenv(WRITE_FAULT, "kill@0")
    with pytest.raises(RunWriteError) as failed:
        write_files({tmp_path / "a.json": b"x"})
    assert str(failed.value) == (f"{tmp_path / 'a.json'}: cannot write it ({WRITE_FAULT}=kill@0 "
                                 "is not kill@N or ERRNO@N, such as ENOSPC@3)")
    assert list(tmp_path.iterdir()) == []


def test_the_trace_names_every_step(tmp_path, monkeypatch):
    trace = tmp_path / "trace"
    monkeypatch.setenv(WRITE_TRACE, str(trace))
    save_checkpoint({"trial": 0, "x": torch.zeros(2)}, tmp_path / "checkpoint.pt")
    write_config(tmp_path, {"task": "cartpole"})
    assert trace.read_text().splitlines() == [
        "1 checkpoint.pt half", "2 checkpoint.pt rename", "3 checkpoint.pt dirsync",
        "4 config.json half", "5 config.json rename", "6 config.json dirsync"]
    assert load_checkpoint(tmp_path / "checkpoint.pt")["trial"] == 0


# --- trials.csv against the checkpoint ---------------------------------------------------------

OLD_COLUMNS = TRIAL_COLUMNS[:TRIAL_COLUMNS.index("at_bound") + 1]
"""The columns of a trial log written before ``value_mse`` and ``region_share``: a resume
reads it as it is."""
HEADER = ",".join(OLD_COLUMNS)
ROWS = ["0,10,-0.038143614,,,0,,0.001302,0.23,,,,,,",
        "1,20,0.10736509,-0.859239,,0.2054,36.21,0.3651,0.84,0.45445,0.275249,1.51035,,10.4741,0",
        "2,30,0.16569296,-2.65977,,0.2571,26.23,0.2652,1.41,0.446467,0.122249,-1.75827,,10.4492,0.025"]


def _log(tmp_path: Path, text: str) -> Path:
    (tmp_path / "trials.csv").write_bytes(text.encode())
    return tmp_path


def _rows(n: int) -> list[dict[str, str]]:
    return [dict(zip(OLD_COLUMNS, r.split(","))) for r in ROWS[:n]]


def test_rows_after_the_checkpoint_are_dropped_with_a_line(tmp_path):
    run = _log(tmp_path, "\r\n".join([HEADER, *ROWS]) + "\r\n")
    assert resumable_trials(run, 2, 30) == (_rows(3), None)
    assert resumable_trials(run, 1, 20) == (_rows(2), (
        f"{run / 'trials.csv'}: dropped 1 row after trial 1, the last one in checkpoint.pt; "
        "trial 2 runs again"))
    assert resumable_trials(run, None) == ([], None)  # no checkpoint: nothing is kept


@pytest.mark.parametrize("cut", [len(ROWS[2]) - 60, len(ROWS[2]) - 3], ids=["before wall_s",
                                                                            "in epistemic"])
def test_a_half_row_is_dropped_and_its_trial_runs_again(tmp_path, cut):
    """An older version appended rows: a kill midway left half of one, cut before the wall_s
    column (a traceback, before) or after it (kept with a half number, before)."""
    run = _log(tmp_path, "\r\n".join([HEADER, *ROWS[:2], ROWS[2][:cut]]))
    assert resumable_trials(run, 1, 20) == (_rows(2), (
        f"{run / 'trials.csv'}: dropped a row cut short after trial 1, the last one in "
        "checkpoint.pt; trial 2 runs again"))


@pytest.mark.parametrize("text, after, message", [
    ("\r\n".join([HEADER, *ROWS[:2], ROWS[2][:-3]]), 2,
     "holds trials 0-1, then a row cut short, but checkpoint.pt is after trial 2"),
    ("\r\n".join([HEADER, *ROWS[:2]]) + "\r\n", 2,
     "holds trials 0-1, but checkpoint.pt is after trial 2"),
    ("\r\n".join([HEADER, ROWS[0], ROWS[2]]) + "\r\n", 1,
     "line 3 is not the row of trial 1 (trial 2), but checkpoint.pt is after trial 1"),
    ("\r\n".join([HEADER, ROWS[0], ROWS[1][:30]]) + "\r\n", 1,
     "line 3 is not the row of trial 1 (6 fields where the header has 15), but checkpoint.pt "
     "is after trial 1"),
    ("\r\n".join([HEADER, ROWS[0], ROWS[1].replace("0.45445", "0.4x")]) + "\r\n", 1,
     "line 3 is not the row of trial 1 (aleatoric is '0.4x', not a number), but checkpoint.pt "
     "is after trial 1"),
    ("\r\n".join([HEADER, *ROWS[:2]]) + "\r\n", 1,
     "trial 1 ended at 20 env steps, but checkpoint.pt holds 30 transitions"),
    ("trial,return,score\r\n", 0, "not a trial log (its header is trial,return,score)"),
    ("trial,env_st", 0, "no header row, but checkpoint.pt is after trial 0"),
])
def test_rows_that_disagree_with_the_checkpoint_are_refused(tmp_path, text, after, message):
    run = _log(tmp_path, text)
    with pytest.raises(RunFileError) as refused:
        resumable_trials(run, after, 30)
    assert str(refused.value) == f"{run / 'trials.csv'}: {message}"


def test_a_missing_trial_log_is_refused(tmp_path):
    with pytest.raises(RunFileError) as refused:
        resumable_trials(tmp_path, 0)
    assert str(refused.value) == f"{tmp_path / 'trials.csv'}: missing, but checkpoint.pt is " \
                                 "after trial 0"


def test_an_older_log_with_fewer_columns_is_kept_as_it_was(tmp_path):
    old = OLD_COLUMNS[:-2]  # before bound_gap and at_bound
    rows = [",".join(r.split(",")[:-2]) for r in ROWS[:2]]
    run = _log(tmp_path, "\r\n".join([",".join(old), *rows]) + "\r\n")
    kept, dropped = resumable_trials(run, 1, 20)
    assert dropped is None and [list(r) for r in kept] == [list(old)] * 2
    log = rundir.TrialLog(run, kept)
    # blank: bound_gap, at_bound, value_mse, region_share
    assert log.contents().decode().splitlines()[2] == rows[1] + ",,,,"


# --- a resume that cannot go on ----------------------------------------------------------------

def _fake_run(tmp_path: Path, rows: int, trial: int = 1, flags: list[str] = FLAGS) -> Path:
    """A run directory as the launcher leaves it after ``trial``, with ``rows`` rows of
    trials.csv; its checkpoint's model loads, its env states are not needed before the
    resume's files are written."""
    settings = resolve(LAUNCHER, flags)
    streams = Streams.from_seed(7)
    model = make_model("ensemble", settings.task, settings.preset, streams, "cpu")
    steps = 10 * (trial + 1)
    run = tmp_path / "run"
    run.mkdir()
    (run / "argv.json").write_text(json.dumps(flags))
    write_config(run, settings.config())
    (run / "code.json").write_text(json.dumps({"commit": None, "dirty": None, "resumed": []}))
    (run / "trials.csv").write_bytes(("\r\n".join([HEADER, *ROWS[:rows]]) + "\r\n").encode())
    save_checkpoint({"trial": trial, "model": model.get_state(), "generators": streams.get_state(),
                     "buffer": {"obs": torch.zeros(steps, 4), "act": torch.zeros(steps, 1),
                                "next_obs": torch.zeros(steps, 4)},
                     "env_rng": None, "eval_env_rng": None}, run / "checkpoint.pt")
    return run


def _files(run: Path) -> dict[str, tuple[bytes, int]]:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(run.iterdir())
            if p.is_file()}


def _launcher(argv):
    return runner.main(LAUNCHER, argv)


@pytest.mark.parametrize("more", [[], ["--trials", "3"]])
def test_a_resume_refused_for_its_rows_changes_nothing(tmp_path, capsys, more):
    """The row of the checkpoint's trial cut short: refused in one line, and code.json,
    argv.json and config.json (which --trials N would rewrite) stay byte for byte."""
    run = _fake_run(tmp_path, rows=1)
    before = _files(run)
    line = usage_error(_launcher, ["--resume", str(run), *more], capsys)
    assert line == (f"{PROG}: error: --resume {run}: {run / 'trials.csv'}: holds trial 0 only, "
                    "but checkpoint.pt is after trial 1")
    assert _files(run) == before


def test_a_checkpoint_without_a_trial_number_changes_nothing(tmp_path, capsys):
    run = _fake_run(tmp_path, rows=2)
    checkpoint = load_checkpoint(run / "checkpoint.pt")
    save_checkpoint({**checkpoint, "trial": "1"}, run / "checkpoint.pt")
    before = _files(run)
    line = usage_error(_launcher, ["--resume", str(run)], capsys)
    assert line == (f"{PROG}: error: {run / 'checkpoint.pt'}: not a checkpoint (its trial is "
                    "'1', not a trial number)")
    assert _files(run) == before


@pytest.mark.parametrize("step, name", [(1, "config.json"), (2, "argv.json"), (3, "code.json"),
                                        (4, "trials.csv"), (5, "config.json")])
def test_a_resume_that_cannot_write_changes_nothing(tmp_path, capsys, monkeypatch, step, name):
    """No space for any of the resume's files (--trials 3 rewrites config.json and argv.json, a
    row after the checkpoint is dropped from trials.csv), or an I/O error before the first
    rename: one line, and every file as it was."""
    run = _fake_run(tmp_path, rows=3)
    before = _files(run)
    kind, reason = ("EIO", "Input/output error") if step == 5 else ("ENOSPC",
                                                                     "No space left on device")
    monkeypatch.setenv(WRITE_FAULT, f"{kind}@{step}")
    line = usage_error(_launcher, ["--resume", str(run), "--trials", "3"], capsys)
    assert line == f"{PROG}: error: --resume {run}: cannot write {name} ({reason}); nothing was " \
                   "changed"
    assert _files(run) == before


def _unshare_works() -> bool:
    try:
        return subprocess.run(["unshare", "-rm", "true"], capture_output=True,
                              timeout=10).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


@pytest.mark.skipif(not _unshare_works(), reason="needs unshare -rm to mount a run read-only")
def test_a_read_only_run_directory_is_one_line(tmp_path):
    """The run directory mounted read-only (a user and mount namespace of the resume's own):
    one line naming the first file it would write, and nothing changed."""
    run = _fake_run(tmp_path, rows=2)
    before = _files(run)
    mount = f"mount --bind {run} {run} && mount -o remount,ro,bind {run} && exec \"$@\""
    proc = subprocess.run(["unshare", "-rm", "sh", "-c", mount, "sh", *CMD, "--resume", str(run)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [
        f"{PROG}: error: --resume {run}: cannot write code.json (Read-only file system); nothing "
        "was changed"]
    assert _files(run) == before


# --- tiny runs killed at their write steps -----------------------------------------------------

def _launch(args: list[str], fault: str | None = None, trace: Path | None = None,
            timeout: float = 600) -> subprocess.CompletedProcess:
    env = dict(os.environ)  # with conftest's XLA cache: an epinet's programs compile once
    env.pop(WRITE_FAULT, None)
    if fault is not None:
        env[WRITE_FAULT] = fault
    if trace is not None:
        env[WRITE_TRACE] = str(trace)
    proc = subprocess.run([*CMD, *args], capture_output=True, text=True, timeout=timeout, env=env)
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


def _results(run: Path) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in read_trials(run / "trials.csv")]


def _done(step: int, name: str) -> int:
    """How many of ``name``'s renames a process killed at write step ``step`` made."""
    return sum(1 for n, stage in WRITES[: step - 1] if n == name and stage == "rename")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """Per model, the uninterrupted run's directory; its write steps must be :data:`WRITES`."""
    runs = {}

    def get(model: str) -> Path:
        if model not in runs:
            out = tmp_path_factory.mktemp(f"reference-{model}")
            trace = out / "trace"
            proc = _launch([*FLAGS, "--model", model, "--out", str(out / "runs")], trace=trace)
            assert proc.returncode == 0, proc.stderr
            steps = [tuple(line.split()[1:]) for line in trace.read_text().splitlines()]
            assert steps == WRITES
            [runs[model]] = (out / "runs").iterdir()
        return runs[model]

    return get


def _check_resumes_to(reference: Path, run: Path, step: int) -> None:
    """After a kill (or a failed write) at ``step`` of a fresh run: the files it left, as the
    steps before it made them, then the resume's one line (or none) and its results."""
    argv, rows = _done(step, "argv.json") > 0, _done(step, "trials.csv") - 1
    trial = _done(step, "checkpoint.pt") - 1
    assert (run / "argv.json").exists() == argv
    if rows >= 0:
        assert len(read_trials(run / "trials.csv")) == rows
    else:
        assert not (run / "trials.csv").exists()
    if trial >= 0:
        assert load_checkpoint(run / "checkpoint.pt")["trial"] == trial
    else:
        assert not (run / "checkpoint.pt").exists()
    if not argv:
        before = _files(run)
        refused = _launch(["--resume", str(run)])
        assert refused.returncode == 2
        assert refused.stderr.splitlines() == [
            f"{PROG}: error: --resume {run}: not a run directory with argv.json and config.json"]
        assert _files(run) == before
        return
    resumed = _launch(["--resume", str(run)])
    assert resumed.returncode == 0, resumed.stderr
    if trial < 0:
        expected = [f"note: --resume {run}: no checkpoint.pt yet (stopped before trial 0 ended); "
                    "starting the run over"]
    elif trial == 2:
        expected = [f"{PROG}: --resume {run}: already finished (2 of 2 trials); nothing to run "
                    "(--trials N continues it to N trials)"]
    elif rows > trial + 1:
        expected = [f"note: {run / 'trials.csv'}: dropped 1 row after trial {trial}, the last one "
                    f"in checkpoint.pt; trial {trial + 1} runs again"]
    else:
        expected = []
    assert resumed.stderr.splitlines() == expected
    assert _results(run) == _results(reference)
    assert same(load_checkpoint(run / "checkpoint.pt"), load_checkpoint(reference / "checkpoint.pt"))
    assert (run / "learning_curve.png").is_file()
    assert _tmp_files(run) == []


ENSEMBLE_STEPS = [1, 4, 5, 8, 9, 10, 11, 12, 13, 14, 15, 17, 20, 23, 26, 29]
EPINET_STEPS = [2, 8, 11, 14, 20, 27]
"""For the ensemble, every stage of the first files and of trial 0's row and checkpoint, then
one stage of each later write; for the epinet, whose runs take longer, steps inside its first
files, each trial's row and checkpoint, and the plot (22 kill points, within ``make test``'s
time; every step of :data:`WRITES` passed when this was written)."""


def _step_id(step: int) -> str:
    name, stage = WRITES[step - 1]
    return f"{step}-{name}-{stage}"


@pytest.mark.slow
@pytest.mark.parametrize("model, step", [
    *[pytest.param("ensemble", s, id=f"ensemble-{_step_id(s)}") for s in ENSEMBLE_STEPS],
    *[pytest.param("epinet", s, id=f"epinet-{_step_id(s)}") for s in EPINET_STEPS]])
def test_a_run_killed_at_any_write_step_resumes_to_the_uninterrupted_run(tmp_path, reference,
                                                                         model, step):
    killed = _launch([*FLAGS, "--model", model, "--out", str(tmp_path)], fault=f"kill@{step}")
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    [run] = tmp_path.iterdir()
    _check_resumes_to(reference(model), run, step)


FAILED_WRITES = [(3, "ENOSPC"), (13, "ENOSPC"), (17, "EIO"), (25, "ENOSPC"), (28, "ENOSPC")]
"""A failing write of the first files, of trial 0's and trial 2's checkpoint, of trial 1's row
and of the plot."""


@pytest.mark.slow
@pytest.mark.parametrize("step, kind", [pytest.param(s, k, id=f"{k}-{_step_id(s)}")
                                        for s, k in FAILED_WRITES])
def test_a_run_whose_write_fails_stops_in_one_line_and_resumes(tmp_path, reference, step, kind):
    out = tmp_path / "runs"
    failed = _launch([*FLAGS, "--model", "ensemble", "--out", str(out)], fault=f"{kind}@{step}")
    assert failed.returncode == 2, failed.stderr
    reason = os.strerror(getattr(errno, kind))
    name = WRITES[step - 1][0]
    if step <= 9:  # the first files: none was put in place, the directory is gone
        assert failed.stderr.splitlines() == [
            f"{PROG}: error: --out {out}: cannot write a run directory there ({name}: {reason})"]
        assert list(out.iterdir()) == []
        return
    [run] = out.iterdir()
    if name == "learning_curve.png":
        tail = f"the run's trials are all kept (--resume {run} draws it)"
    else:
        # printed with the interpreter that ran it, both paths absolute: it runs as printed
        tail = (f"continue the run from its last checkpoint with: "
                f"{shlex.quote(os.path.abspath(sys.executable))} -m runs.cartpole "
                f"--resume {shlex.quote(str(run))}")
    assert failed.stderr.splitlines() == [
        f"{PROG}: error: {run / name}: cannot write it ({reason}); {tail}"]
    assert _tmp_files(run) == []
    _check_resumes_to(reference("ensemble"), run, step)


@pytest.mark.slow
@pytest.mark.parametrize("model", ["ensemble", "epinet"])
def test_a_resume_killed_again_and_again_ends_as_the_uninterrupted_run(tmp_path, reference, model):
    """Killed in trial 1's checkpoint, then its resume killed among its own first files (code.json
    in place, trials.csv not) and the next resume in trial 1's checkpoint again."""
    ref = reference(model)
    out = tmp_path / "runs"
    first = _launch([*FLAGS, "--model", model, "--out", str(out)], fault="kill@19")
    assert first.returncode == -signal.SIGKILL
    [run] = out.iterdir()
    note = (f"note: {run / 'trials.csv'}: dropped 1 row after trial 0, the last one in "
            "checkpoint.pt; trial 1 runs again")
    # the resume writes code.json and trials.csv (steps 1-5), then trial 1's row (6-8) and
    # checkpoint (9-11): killed before trials.csv's rename, then before the checkpoint's
    for fault, lines in (("kill@4", []), ("kill@10", [note])):
        again = _launch(["--resume", str(run)], fault=fault)
        assert again.returncode == -signal.SIGKILL
        assert again.stderr.splitlines() == lines
        assert [r["trial"] for r in read_trials(run / "trials.csv")] == ["0", "1"]
        assert load_checkpoint(run / "checkpoint.pt")["trial"] == 0
    last = _launch(["--resume", str(run)])
    assert last.returncode == 0 and last.stderr.splitlines() == [note]
    assert _results(run) == _results(ref)
    assert same(load_checkpoint(run / "checkpoint.pt"), load_checkpoint(ref / "checkpoint.pt"))
    code = json.loads((run / "code.json").read_text())
    assert [r["after_trial"] for r in code["resumed"]] == [0, 0, 0]  # each resume that began
