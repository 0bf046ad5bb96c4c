"""Every launcher runs end to end on tiny settings, for each of its task variants, and rejects
bad input in one line with exit code 2."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from runs.launch import runner
from runs.launch.launchers import LAUNCHERS
from runs.rundir import read_trials
from usage import usage_error

TINY = ["--trials", "1", "--episode-length", "6", "--population", "10", "--particles", "5",
        "--horizon", "3", "--no-progress", "--threads", "1"]
CASES = [(name, env) for name, launcher in LAUNCHERS.items() for env in launcher.envs
         if name != "cartpole"]  # cartpole: tests/test_cli.py

# a launcher module run as -m runs it, on a machine without bfloat16 matmuls
_WITHOUT_BFLOAT16 = """
import runpy, sys
from pets_torch import precision
precision.native_bfloat16 = lambda device: False  # as on a CPU without bfloat16 matmuls
runpy.run_module(sys.argv.pop(1), run_name="__main__", alter_sys=True)
"""


@pytest.mark.slow
@pytest.mark.parametrize("launcher, env", CASES)
def test_launcher_runs_each_variant(tmp_path, launcher, env):
    proc = subprocess.run([sys.executable, "-c", _WITHOUT_BFLOAT16, f"runs.{launcher}", "--env",
                           env, *TINY, "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    run_dir = Path(proc.stdout.strip().splitlines()[-1].removeprefix("results: "))
    rows = read_trials(run_dir / "trials.csv")
    assert [r["trial"] for r in rows] == ["0", "1"]
    assert all(r["return"] not in ("", "nan") for r in rows)
    # --dtype auto without bfloat16 hardware: float32, with a note where the preset asked for
    # bfloat16 (every fast preset but mountain car's and its noisy TV's, which plan in float32)
    planned = json.loads((run_dir / "config.json").read_text())["model_config"]["planning_dtype"]
    assert planned == "float32"
    assert ("note: planning in float32" in proc.stderr) == (not env.startswith("mountain_car"))


def _main(launcher: str):
    """The launcher's ``main`` as its module's ``__main__`` calls it, taking ``argv``."""
    spec = LAUNCHERS[launcher]
    return lambda argv: runner.main(spec, argv)


@pytest.mark.parametrize("launcher", sorted(LAUNCHERS))
def test_launcher_rejects_other_tasks_env(launcher, capsys):
    line = usage_error(_main(launcher), ["--env", "pong"], capsys)
    assert line.startswith(f"python -m runs.{launcher}: error: ") and "invalid choice: 'pong'" in line


@pytest.mark.parametrize("launcher", sorted(LAUNCHERS))
def test_unwritable_out_is_one_line_naming_it(launcher, capsys):
    # no --threads: a run sets torch's thread count before it makes its directory, and this
    # process goes on to other tests
    threads = torch.get_num_threads()
    line = usage_error(_main(launcher), ["--trials", "1", "--no-progress", "--out", "/proc/x"],
                       capsys)
    assert line.startswith(f"python -m runs.{launcher}: error: --out /proc/x: ")
    assert torch.get_num_threads() == threads


def test_every_family_has_its_launcher_module():
    root = Path(__file__).resolve().parents[1] / "runs"
    for family in LAUNCHERS:
        assert (root / f"{family}.py").is_file(), family


_XLA_PROBE = """
import json, os, sys
from runs.launch import runner
from runs.launch.launchers import Launcher
seen = {}
def spy(name, *args):  # the env as the model is built, then stop: the flags are the point
    seen["flags"], seen["jax"] = os.environ.get("XLA_FLAGS"), "jax" in sys.modules
    raise SystemExit(0)
runner.build_model = spy
try:
    runner.main(Launcher("python -m runs.cartpole", {"cartpole": ""}, "cartpole"), sys.argv[1:])
finally:
    print(json.dumps(seen))
"""


@pytest.mark.parametrize("argv, env, flags", [
    (["--model", "epinet", "--threads", "1"], {}, "--xla_cpu_multi_thread_eigen=false"),
    (["--model", "epinet", "--threads", "1"], {"XLA_FLAGS": "--xla_dump_to=/tmp/x"},
     "--xla_dump_to=/tmp/x --xla_cpu_multi_thread_eigen=false"),
    (["--model", "epinet", "--threads", "1"], {"XLA_FLAGS": "--xla_cpu_multi_thread_eigen=true"},
     "--xla_cpu_multi_thread_eigen=true"),  # the user's own setting wins
    (["--model", "epinet", "--threads", "2"], {}, None),
    (["--model", "epinet"], {}, None),
    (["--model", "ensemble", "--threads", "1"], {}, None),
])
def test_one_thread_keeps_an_epinet_runs_xla_on_one_thread(tmp_path, argv, env, flags):
    base = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    proc = subprocess.run([sys.executable, "-c", _XLA_PROBE, *argv, "--trials", "1",
                           "--out", str(tmp_path), "--no-tensorboard", "--no-progress"],
                          capture_output=True, text=True, timeout=120, env={**base, **env},
                          cwd=Path(__file__).resolve().parents[1])
    seen = json.loads(proc.stdout.strip().splitlines()[-1])
    assert seen == {"flags": flags if flags is not None else env.get("XLA_FLAGS"), "jax": False}
