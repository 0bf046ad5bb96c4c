"""Every launcher runs end to end on tiny settings, for each of its task variants."""
import subprocess
import sys
from pathlib import Path

import pytest

from runs.launchers import LAUNCHERS
from runs.results import read_trials

TINY = ["--trials", "1", "--episode-length", "6", "--population", "10", "--particles", "5",
        "--horizon", "3", "--no-progress", "--threads", "1"]
CASES = [(name, env) for name, launcher in LAUNCHERS.items() for env in launcher.envs
         if name != "cartpole"]  # cartpole: tests/test_cli.py


@pytest.mark.slow
@pytest.mark.parametrize("launcher, env", CASES)
def test_launcher_runs_each_variant(tmp_path, launcher, env):
    proc = subprocess.run([sys.executable, "-m", f"runs.{launcher}", "--env", env, *TINY,
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    run_dir = Path(proc.stdout.strip().splitlines()[-1].removeprefix("results: "))
    rows = read_trials(run_dir / "trials.csv")
    assert [r["trial"] for r in rows] == ["0", "1"]
    assert all(r["return"] not in ("", "nan") for r in rows)


@pytest.mark.parametrize("launcher", sorted(LAUNCHERS))
def test_launcher_rejects_other_tasks_env(launcher):
    proc = subprocess.run([sys.executable, "-m", f"runs.{launcher}", "--env", "pong"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "invalid choice: 'pong'" in proc.stderr
    assert proc.stderr.count("\n") == 1
