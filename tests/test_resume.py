"""--resume: a run killed midway continues to the same results as an uninterrupted run (CPU)."""
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from runs import record, rundir
from runs.launch import runner
from runs.launch.launchers import LAUNCHERS
from runs.launch.settings import without_flag
from runs.rundir import read_trials, write_config

TINY = ["--trials", "3", "--episode-length", "25", "--population", "20", "--particles", "5",
        "--horizon", "5", "--no-progress", "--threads", "1", "--seed", "7"]
CMD = [sys.executable, "-m", "runs.cartpole"]


def _run_dir(stdout: str) -> Path:
    return Path(stdout.strip().splitlines()[-1].removeprefix("results: "))


@pytest.mark.slow
@pytest.mark.parametrize("model", ["ensemble", "epinet"])
def test_killed_run_resumes_to_identical_results(tmp_path, model):
    flags = [*TINY, "--model", model]
    head, _ = rundir.git_commit(rundir.REPO, exclude=rundir.REPO / record.DEFAULT_DEST)
    # The three processes run the same XLA programs (an epinet's): compiled once, by the first,
    # and loaded by the others from the run-wide cache that conftest.py names in the environment.
    env = dict(os.environ)
    full = subprocess.run([*CMD, *flags, "--out", str(tmp_path / "full")], capture_output=True,
                          text=True, timeout=600, env=env)
    assert full.returncode == 0, full.stderr
    reference = read_trials(_run_dir(full.stdout) / "trials.csv")

    out = tmp_path / "killed"
    proc = subprocess.Popen([*CMD, *flags, "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.time() + 300
    while time.time() < deadline:
        dirs = list(out.glob("*/trials.csv"))
        if dirs and len(read_trials(dirs[0])) >= 2 and (dirs[0].parent / "checkpoint.pt").exists():
            break  # trial 1 is written; trials 2-3 are not
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    run_dir = dirs[0].parent
    assert len(read_trials(run_dir / "trials.csv")) < len(reference)  # it really was cut short

    resumed = subprocess.run([*CMD, "--resume", str(run_dir)], capture_output=True, text=True,
                             timeout=600, env=env)
    assert resumed.returncode == 0, resumed.stderr
    assert _run_dir(resumed.stdout) == run_dir
    rows = read_trials(run_dir / "trials.csv")
    assert [r["trial"] for r in rows] == ["0", "1", "2", "3"]
    for col in ("return", "model_loss", "epistemic", "heldout_nll"):
        assert [r[col] for r in rows] == [r[col] for r in reference], col
    # the code that ran it: the start, then the resume after the last checkpointed trial, both
    # by this checkout (whose HEAD was what it was when the runs started)
    code = json.loads((run_dir / "code.json").read_text())
    assert code["commit"] == head
    [resume] = code["resumed"]
    assert resume["commit"] == head and 0 <= resume["after_trial"] <= 2  # the checkpoint it found


def test_resume_of_a_non_run_is_a_clean_error(tmp_path):
    proc = subprocess.run([*CMD, "--resume", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "not a run directory" in proc.stderr


def _fake_run_dir(tmp_path, checkpoint: dict) -> Path:
    """A run directory as the launcher writes it, its config.json as its flags resolve today."""
    import json

    launcher = LAUNCHERS["cartpole"]
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "argv.json").write_text(json.dumps(TINY))
    write_config(run_dir, runner.resolved_settings(launcher, TINY))
    torch.save(checkpoint, run_dir / "checkpoint.pt")
    return run_dir


def _resume_error(run_dir: Path) -> str:
    proc = subprocess.run([*CMD, "--resume", str(run_dir)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1, proc.stderr
    return proc.stderr


def test_resume_goes_on_with_the_settings_of_its_config_json(tmp_path, capsys):
    """A preset changed since the run started: the run goes on with the settings its
    finished trials had (its config.json), not today's, and a note names the first that
    today's presets would change."""
    import json

    from runs.launch.settings import resolve

    run_dir = _fake_run_dir(tmp_path, {})
    config = json.loads((run_dir / "config.json").read_text())
    config["planner"]["cem"]["population"] += 1
    config["model_config"]["epochs"] += 2
    (run_dir / "config.json").write_text(json.dumps(config))
    settings = resolve(LAUNCHERS["cartpole"], ["--resume", str(run_dir)])
    assert settings.preset.planner.cem.population == 21
    assert settings.model_config.epochs == config["model_config"]["epochs"]
    assert settings.config() == config
    err = capsys.readouterr().err
    assert "today's presets give another 'planner.cem.population' (saved 21, today 20)" in err
    assert json.loads((run_dir / "config.json").read_text()) == config  # left as it was


def test_resume_refuses_a_config_json_with_a_setting_this_version_lacks(tmp_path):
    import json

    run_dir = _fake_run_dir(tmp_path, {})
    config = json.loads((run_dir / "config.json").read_text())
    config["planner"]["cem"]["temperature"] = 2.0
    (run_dir / "config.json").write_text(json.dumps(config))
    err = _resume_error(run_dir)
    assert "'planner.cem.temperature' is not a setting of this version's CEMConfig" in err


def test_resume_refuses_a_checkpoint_without_todays_random_streams(tmp_path):
    old = {"trial": 0, "buffer": None, "model": None, "env_rng": None, "eval_env_rng": None,
           "generators": {name: torch.Generator().get_state() for name in ("init", "train", "plan")}}
    err = _resume_error(_fake_run_dir(tmp_path, old))
    assert "holds the random streams init, plan, train" in err


def test_resume_keeps_the_dtype_the_run_started_in(tmp_path, monkeypatch):
    """``--dtype auto`` depends on the CPU: a bfloat16 run moved to a CPU without bfloat16
    matmuls goes on in bfloat16 (same results), and one started in float32 stays float32."""
    from pets_torch import precision
    from runs.launch.settings import resolve

    launcher = LAUNCHERS["cartpole"]
    for native, dtype in ((True, "bfloat16"), (False, "float32")):
        monkeypatch.setattr(precision, "native_bfloat16", lambda device, native=native: native)
        (tmp_path / dtype).mkdir()
        run_dir = _fake_run_dir(tmp_path / dtype, {})
        saved = json.loads((run_dir / "config.json").read_text())
        assert saved["model_config"]["planning_dtype"] == dtype
        monkeypatch.setattr(precision, "native_bfloat16", lambda device, native=native: not native)
        settings = resolve(launcher, ["--resume", str(run_dir)])
        assert settings.model_config.planning_dtype == dtype and not settings.dtype_fallback
        assert settings.config() == saved


def test_resume_keeps_the_optimizer_the_run_started_with(tmp_path):
    """A run started on its preset's default optimiser goes on with that optimiser after the
    default changed (cartpole's CEM became iCEM): its argv names none."""
    from runs.launch.settings import resolve

    launcher = LAUNCHERS["cartpole"]
    run_dir = _fake_run_dir(tmp_path, {})
    cem_argv = [*TINY, "--optimizer", "cem"]  # what the default resolved to when it was CEM
    write_config(run_dir, runner.resolved_settings(launcher, cem_argv))
    saved = json.loads((run_dir / "config.json").read_text())
    assert json.loads((run_dir / "argv.json").read_text()) == TINY
    settings = resolve(launcher, ["--resume", str(run_dir)])
    assert settings.preset.planner.cem.optimizer == "cem" and settings.config() == saved
    today = resolve(launcher, TINY)  # a fresh run without --optimizer plans with iCEM
    assert today.preset.planner.cem.optimizer == "icem"


def test_a_checkpoint_whose_model_does_not_load_is_refused_before_the_run_is_touched(tmp_path):
    """An old ensemble checkpoint whose log-variance bounds had crossed: one line and exit 2,
    and code.json gets no resume (it would name code that never ran a trial of the run)."""
    from pets_torch.loop import Streams
    from runs.launch.presets import make_model
    from runs.launch.settings import resolve

    settings = resolve(LAUNCHERS["cartpole"], TINY)
    streams = Streams.from_seed(7)
    state = make_model("ensemble", settings.task, settings.preset, streams, "cpu").get_state()
    params = dict(state["params"])
    params.pop("raw_logvar_gap")
    params["max_logvar"] = params["min_logvar"] - 1.0  # the old parameterisation, crossed
    checkpoint = {"trial": 1, "buffer": None, "model": {**state, "params": params},
                  "generators": streams.get_state(), "env_rng": None, "eval_env_rng": None}
    run_dir = _fake_run_dir(tmp_path, checkpoint)
    code = {"commit": None, "dirty": None, "resumed": []}
    (run_dir / "code.json").write_text(json.dumps(code))
    err = _resume_error(run_dir)
    assert err.startswith(f"python -m runs.cartpole: error: --resume {run_dir}: its checkpoint's "
                          "model does not load into the model its settings make: the "
                          "checkpoint's log-variance bounds have crossed on "), err
    assert json.loads((run_dir / "code.json").read_text()) == code
    assert not (run_dir / "trials.csv").exists()


@pytest.mark.slow
def test_resuming_a_finished_run_says_so_and_changes_nothing(tmp_path):
    """Nothing to continue: no resume is added to code.json (which runs.record would publish
    as a cut-off run), and trials.csv and the checkpoint stay as the run left them."""
    flags = [*TINY[:1], "2", *TINY[2:]]  # 2 trials
    full = subprocess.run([*CMD, *flags, "--out", str(tmp_path)], capture_output=True, text=True,
                          timeout=600)
    assert full.returncode == 0, full.stderr
    run_dir = _run_dir(full.stdout)
    kept = {name: ((run_dir / name).read_bytes(), (run_dir / name).stat().st_mtime_ns)
            for name in ("code.json", "trials.csv", "checkpoint.pt", "learning_curve.png")}
    again = subprocess.run([*CMD, "--resume", str(run_dir)], capture_output=True, text=True,
                           timeout=300)
    assert again.returncode == 0, again.stderr
    assert again.stderr.splitlines() == [
        f"python -m runs.cartpole: --resume {run_dir}: already finished (2 of 2 trials); "
        "nothing to run (--trials N continues it to N trials)"]
    assert again.stdout.splitlines() == full.stdout.splitlines()[-2:]  # the returns, the directory
    assert {name: ((run_dir / name).read_bytes(), (run_dir / name).stat().st_mtime_ns)
            for name in kept} == kept
    assert json.loads(kept["code.json"][0])["resumed"] == []
    # the last row cut after its return: refused in one line, not called finished
    rows = kept["trials.csv"][0].decode().splitlines(keepends=True)
    (run_dir / "trials.csv").write_text("".join([*rows[:-1], ",".join(rows[-1].split(",")[:3]) + "\n"]))
    cut = subprocess.run([*CMD, "--resume", str(run_dir)], capture_output=True, text=True,
                         timeout=300)
    assert cut.returncode == 2 and cut.stderr.splitlines() == [
        f"python -m runs.cartpole: error: {run_dir / 'trials.csv'}: line 4 is not the row of "
        "trial 2 (3 fields where the header has 17)"]


@pytest.mark.slow
def test_trials_continues_a_finished_run_as_if_it_had_started_with_them(tmp_path):
    full = subprocess.run([*CMD, *TINY, "--out", str(tmp_path / "full")], capture_output=True,
                          text=True, timeout=600)  # 3 trials
    assert full.returncode == 0, full.stderr
    reference = read_trials(_run_dir(full.stdout) / "trials.csv")
    short = subprocess.run([*CMD, *TINY[:1], "2", *TINY[2:], "--out", str(tmp_path / "short")],
                           capture_output=True, text=True, timeout=600)
    assert short.returncode == 0, short.stderr
    run_dir = _run_dir(short.stdout)
    fewer = subprocess.run([*CMD, "--resume", str(run_dir), "--trials", "1"], capture_output=True,
                           text=True, timeout=300)
    assert fewer.returncode == 2 and fewer.stderr.splitlines() == [
        f"python -m runs.cartpole: error: --trials 1: {run_dir} has 2 finished trials; pass "
        "more to continue it"]
    more = subprocess.run([*CMD, "--resume", str(run_dir), "--trials", "3"], capture_output=True,
                          text=True, timeout=600)
    assert more.returncode == 0, more.stderr
    rows = read_trials(run_dir / "trials.csv")
    assert [r["trial"] for r in rows] == ["0", "1", "2", "3"]
    for col in ("return", "model_loss", "epistemic", "heldout_nll"):
        assert [r[col] for r in rows] == [r[col] for r in reference], col
    argv = json.loads((run_dir / "argv.json").read_text())
    assert argv.count("--trials") == 1 and argv[-2:] == ["--trials", "3"]
    assert json.loads((run_dir / "config.json").read_text())["trials"] == 3
    again = subprocess.run([*CMD, "--resume", str(run_dir)], capture_output=True, text=True,
                           timeout=300)
    assert again.returncode == 0 and "already finished (3 of 3 trials)" in again.stderr


@pytest.mark.parametrize("launcher", ["pusher", "custom"])
def test_a_run_of_another_launchers_task_names_the_launcher_that_resumes_it(tmp_path, launcher):
    """runs.custom too: its parser would otherwise refuse the run's saved ``--env cartpole``."""
    run_dir = _fake_run_dir(tmp_path, {})  # a cartpole run
    proc = subprocess.run([sys.executable, "-m", f"runs.{launcher}", "--resume", str(run_dir)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        f"python -m runs.{launcher}: error: --resume {run_dir}: a run of cartpole, which "
        f"python -m runs.{launcher} does not run; continue it with python -m runs.cartpole "
        f"--resume {run_dir}"]


def test_ctrl_c_names_the_command_that_continues_the_run(tmp_path, monkeypatch, capsys):
    """The interrupted run's message says how to go on; the dtype note says how to insist."""
    from pets_torch import precision
    from runs.launch.settings import resolve

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run_pets", interrupted)
    monkeypatch.setattr(precision, "native_bfloat16", lambda device: False)
    settings = resolve(LAUNCHERS["cartpole"], [*TINY, "--no-tensorboard", "--out", str(tmp_path)])
    assert settings.dtype_fallback  # the fast preset plans in bfloat16
    with pytest.raises(SystemExit) as stopped:
        runner.run(settings)
    assert stopped.value.code == 130
    [run_dir] = tmp_path.iterdir()
    note, stop = capsys.readouterr().err.splitlines()
    assert note == (
        "note: planning in float32, not the preset's bfloat16: cpu has no bfloat16 matmuls in "
        "hardware; pass --dtype bfloat16 to plan in bfloat16 anyway (emulated, many times slower)")
    head, command = stop.split("; continue with: ")
    assert head == f"interrupted; finished trials are in {run_dir / 'trials.csv'}"
    # the command runs as printed: its interpreter is this one (the venv's), not a bare python
    exe, rest = command.split(" ", 1)
    assert exe != "python" and Path(exe).resolve() == Path(sys.executable).resolve()
    assert rest == f"-m runs.cartpole --resume {run_dir}"


def test_the_printed_resume_command_runs_as_printed_from_any_directory(tmp_path, monkeypatch,
                                                                       capsys):
    """A run started with a relative ``--out`` that holds a space: the command printed on
    Ctrl-C names the interpreter and the run directory by absolute, shell-quoted paths, and
    continues the run when pasted into a shell in another directory."""
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    from runs.launch.settings import resolve

    monkeypatch.setattr(runner, "run_pets", interrupted)
    (tmp_path / "project").mkdir()
    monkeypatch.chdir(tmp_path / "project")
    flags = ["--trials", "1", *TINY[2:], "--no-tensorboard", "--out", "my runs"]
    with pytest.raises(SystemExit) as stopped:
        runner.run(resolve(LAUNCHERS["cartpole"], flags))
    assert stopped.value.code == 130
    [run_dir] = (tmp_path / "project" / "my runs").iterdir()
    command = capsys.readouterr().err.splitlines()[-1].split("; continue with: ")[1]
    assert shlex.split(command) == [os.path.abspath(sys.executable), "-m", "runs.cartpole",
                                    "--resume", str(run_dir)]
    assert f"--resume '{run_dir}'" in command  # quoted: the space stays inside the path
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    resumed = subprocess.run(command, shell=True, cwd=elsewhere, capture_output=True, text=True,
                             timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert [r["trial"] for r in read_trials(run_dir / "trials.csv")] == ["0", "1"]
    assert list(elsewhere.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("model", ["ensemble", "epinet"])
def test_dtype_on_resume_plans_the_later_trials_in_it_and_says_from_when(tmp_path, model):
    """A run moved to a CPU that would emulate its planning dtype goes on in another one: its
    argv.json and config.json say the new dtype (a later plain resume keeps it), code.json and
    the record say after which trial it changed."""
    from runs.launch.settings import resolve

    flags = [*TINY[:1], "1", *TINY[2:], "--dtype", "float32", "--model", model]  # 1 trial
    first = subprocess.run([*CMD, *flags, "--out", str(tmp_path)], capture_output=True,
                           text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    run_dir = _run_dir(first.stdout)
    more = subprocess.run([*CMD, "--resume", str(run_dir), "--trials", "2", "--dtype", "bfloat16"],
                          capture_output=True, text=True, timeout=600)
    assert more.returncode == 0, more.stderr
    assert [r["trial"] for r in read_trials(run_dir / "trials.csv")] == ["0", "1", "2"]
    argv = json.loads((run_dir / "argv.json").read_text())
    assert argv.count("--dtype") == 1 and argv[argv.index("--dtype") + 1] == "bfloat16"
    config = json.loads((run_dir / "config.json").read_text())
    assert config["model_config"]["planning_dtype"] == "bfloat16" and config["trials"] == 2
    code = json.loads((run_dir / "code.json").read_text())
    assert code["planning_dtype"] == "float32"
    assert [(r["after_trial"], r["planning_dtype"]) for r in code["resumed"]] == [(1, "bfloat16")]
    assert rundir.resume_changes(code, "planning_dtype") == ["bfloat16 after trial 1"]
    launcher = LAUNCHERS["cartpole"]
    later = resolve(launcher, ["--resume", str(run_dir), "--trials", "3"])
    assert later.model_config.planning_dtype == "bfloat16"
    target = record.record_run(run_dir, tmp_path / "records", name="moved")
    meta = json.loads((target / "run.json").read_text())
    assert meta["planning_dtype_changes"] == ["bfloat16 after trial 1"]


def test_resume_changes_of_an_old_code_record():
    """A code.json from before resumes noted their dtype: no change is claimed; one whose start
    was filled in at the first resume that did."""
    assert rundir.resume_changes({"commit": "a", "resumed": [{"after_trial": 3}]},
                                "planning_dtype") == []
    code = {"planning_dtype": "bfloat16", "resumed": [
        {"after_trial": 3}, {"after_trial": 11, "planning_dtype": "float32"},
        {"after_trial": 14, "planning_dtype": "float32"}]}
    assert rundir.resume_changes(code, "planning_dtype") == ["float32 after trial 11"]


def test_a_second_start_of_the_same_settings_names_the_unfinished_run(tmp_path, monkeypatch,
                                                                       capsys):
    """``make run`` typed again: before the fresh start beside it, one line names the
    unfinished run of the same settings and the command that continues it; a start of other
    settings says nothing."""
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run_pets", interrupted)
    flags = [*TINY, "--no-tensorboard", "--out", str(tmp_path)]
    for argv in (flags, flags, [*without_flag(flags, "--seed"), "--seed", "8"]):
        with pytest.raises(SystemExit):
            runner.main(LAUNCHERS["cartpole"], argv)
    first, second, other = sorted(tmp_path.iterdir(), key=lambda p: p.stat().st_mtime_ns)
    assert second.name == f"{first.name}-2" and other.name.endswith("-s8")
    err = capsys.readouterr().err.splitlines()
    notes = [line for line in err if line.startswith("note: ") and "unfinished" in line]
    assert notes == [
        f"note: {first} holds an unfinished run of these settings (0 of 3 trials); a new one "
        f"starts beside it; to continue that one instead: "
        f"{runner.resume_command('python -m runs.cartpole', first)}"]
    stops = [i for i, line in enumerate(err) if line.startswith("interrupted")]
    assert stops[0] < err.index(notes[0]) < stops[1]  # said before the second start began
    assert runner.resume_command("python -m runs.cartpole", first).endswith(
        f" -m runs.cartpole --resume {first}")
