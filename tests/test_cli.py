"""The launcher: one-line errors with exit code 2, run directories, and same-seed determinism."""
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

from runs import rundir
from runs.launch import runner
from runs.launch.launchers import LAUNCHERS
from runs.rundir import TRIAL_COLUMNS, read_trials
from usage import usage_error

TINY = ["--trials", "2", "--episode-length", "15", "--population", "20", "--particles", "5",
        "--horizon", "5", "--no-progress", "--threads", "1"]


def _run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "runs.cartpole", *args], capture_output=True,
                          text=True, timeout=300)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--model", "mlp"], "invalid choice: 'mlp'"),
        (["--propagation", "ts2"], "invalid choice: 'ts2'"),
        (["--preset", "slow"], "invalid choice: 'slow'"),
        (["--env", "pong"], "invalid choice: 'pong'"),
        (["--trials", "0"], "0 must be >= 1"),
        (["--seed", "x"], "'x' is not an integer"),
        (["--particles", "7"], "must be a multiple of num_members=5"),
        (["--replan-every", "30"], "replan_every=30 must be in [1, horizon=25]"),
        (["--frobnicate"], "unrecognized arguments: --frobnicate"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, needle, capsys):
    launcher = LAUNCHERS["cartpole"]
    line = usage_error(lambda argv: runner.main(launcher, argv), args, capsys)
    assert line.startswith("python -m runs.cartpole: error: ") and needle in line


def test_bad_input_from_the_shell_is_one_line_and_exit_2():
    """The same contract end to end, as a process: no traceback reaches the terminal."""
    proc = _run("--particles", "7")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "must be a multiple of num_members=5" in lines[0]
    assert "Traceback" not in proc.stderr


def test_help_explains_flags():
    proc = _run("--help")
    assert proc.returncode == 0
    for flag in ("--model", "--propagation", "--trials", "--seed", "--preset", "--env", "--out",
                 "--device"):
        assert flag in proc.stdout


def _git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(rundir.REPO), *args], capture_output=True, text=True,
                          check=True).stdout.strip()


def _first_cpu_model_name() -> str | None:
    """The first ``model name`` of /proc/cpuinfo, read here rather than by the code under test."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    names = [line.split(":", 1)[1].strip() for line in text.splitlines()
             if line.startswith("model name")]
    return names[0] if names else None


@pytest.mark.slow
def test_run_writes_outputs_and_same_seed_gives_same_returns(tmp_path):
    # What code.json must say, from git itself: HEAD, and whether the tree differs from it
    # outside the records (docs/results), which the launcher leaves out of "dirty".
    head = _git("rev-parse", "HEAD")
    dirty = bool(_git("status", "--porcelain", "--", ".", ":(exclude)docs/results"))
    cpu_name = _first_cpu_model_name()
    runs = []
    for _ in range(2):
        # --dtype float32: the dtype recorded is then known here, whatever this CPU's bfloat16
        proc = _run(*TINY, "--seed", "3", "--dtype", "float32", "--out", str(tmp_path))
        assert proc.returncode == 0, proc.stderr
        run_dir = Path(proc.stdout.strip().splitlines()[-1].removeprefix("results: "))
        runs.append(run_dir)
        assert proc.stdout.splitlines()[-2] == runner.outcome(run_dir)  # the returns, above it
    assert runs[0] != runs[1] and runs[0].parent == runs[1].parent == tmp_path  # no overwrite
    for run_dir in runs:
        assert (run_dir / "config.json").is_file()
        config = json.loads((run_dir / "config.json").read_text())
        assert config["model_config"]["planning_dtype"] == "float32"
        code = json.loads((run_dir / "code.json").read_text())
        cpu, host, pid = code.pop("cpu"), code.pop("host"), code.pop("pid")
        assert host == platform.node() and isinstance(pid, int) and pid != os.getpid()
        assert code == {"commit": head, "dirty": dirty, "resumed": [], "planning_dtype": "float32"}
        if cpu_name is not None:  # "AMD EPYC (family 25 model 17, AVX512-BF16)": the name first
            assert cpu.split(" (")[0] == cpu_name
        assert (run_dir / "learning_curve.png").stat().st_size > 1000
        with (run_dir / "trials.csv").open() as f:
            assert tuple(f.readline().strip().split(",")) == TRIAL_COLUMNS
    rows = [read_trials(r / "trials.csv") for r in runs]
    assert [r["trial"] for r in rows[0]] == ["0", "1", "2"]
    assert [r["holdout_mse"] for r in rows[0]] == ["", "", ""]
    assert [r["return"] for r in rows[0]] == [r["return"] for r in rows[1]]
    assert [r["model_loss"] for r in rows[0]] == [r["model_loss"] for r in rows[1]]
    other = _run(*TINY, "--seed", "4", "--dtype", "float32", "--out", str(tmp_path))
    other_dir = Path(other.stdout.strip().splitlines()[-1].removeprefix("results: "))
    assert read_trials(other_dir / "trials.csv")[1]["return"] != rows[0][1]["return"]


@pytest.mark.slow
def test_eval_every_leaves_the_training_trials_unchanged(tmp_path):
    """Evaluation episodes plan from a stream of their own, not the training planner's."""
    launcher = LAUNCHERS["cartpole"]
    runs = {}
    for eval_every in ("0", "1"):
        run = runner.main(launcher,
                       [*TINY, "--seed", "5", "--eval-every", eval_every, "--out", str(tmp_path)])
        runs[eval_every] = read_trials(run / "trials.csv")
    assert all(r["eval_return"] == "" for r in runs["0"])
    assert all(r["eval_return"] != "" for r in runs["1"][1:])
    for col in ("return", "model_loss", "epistemic", "heldout_nll"):
        assert [r[col] for r in runs["0"]] == [r[col] for r in runs["1"]], col


def test_the_outcome_line_gives_the_best_and_last_mpc_returns(tmp_path):
    """Trial 0 (random actions) is not a return the run planned: 500 does not count."""
    rows = ["trial,return", "0,500", "1,10.25", "2,30", "3,-20.04"]
    (tmp_path / "trials.csv").write_text("\n".join(rows) + "\n")
    assert runner.outcome(tmp_path) == "best return 30.0 (trial 2), last -20.0 (trial 3)"
    (tmp_path / "trials.csv").write_text("trial,return\n0,500\n")
    assert runner.outcome(tmp_path) == ""  # stopped before its first MPC trial
