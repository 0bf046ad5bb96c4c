"""Every launcher runs end to end on tiny settings, for each of its task variants, and rejects
bad input in one line with exit code 2."""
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


@pytest.mark.parametrize("launcher", sorted(LAUNCHERS))
def test_unwritable_out_is_one_line_naming_it(launcher):
    proc = subprocess.run([sys.executable, "-m", f"runs.{launcher}", *TINY, "--out", "/proc/x"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith(f"python -m runs.{launcher}: error: --out /proc/x: ")


def test_every_family_has_its_launcher_module():
    root = Path(__file__).resolve().parents[1] / "runs"
    for family in LAUNCHERS:
        assert (root / f"{family}.py").is_file(), family
