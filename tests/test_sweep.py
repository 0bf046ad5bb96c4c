"""The Ray sweep, on a real local Ray: its runs equal the launcher's, a killed sweep restarts to
the same results, a failing run is reported without stopping the others, bad flags exit 2."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from runs import compare, rundir, sweep
from runs.drive import plan, ray_runs, reuse
from runs.launch import runner
from runs.launch.launchers import LAUNCHERS
from runs.launch.settings import resolve
from runs.rundir import read_trials
from usage import usage_error

TINY = ["--episode-length", "10", "--population", "20", "--particles", "5", "--horizon", "5"]
TIMING = {"train_s", "plan_ms_per_step", "episode_s", "wall_s"}
"""Columns that measure time, not results; every other column must match exactly."""
SWEEP = [sys.executable, "-m", "runs.sweep"]


def _sweep(out: Path, seeds: str, trials: int, extra: list[str], *more: str,
           timeout: float = 300) -> subprocess.CompletedProcess:
    """The sweep as a user runs it: one CPU per run on at most this machine's 2 cores."""
    return subprocess.run([*SWEEP, "--envs", "cartpole", "--seeds", seeds, "--trials", str(trials),
                           "--cpus-per-run", "1", "--refresh", "1", "--out", str(out), *more,
                           "--", *extra], capture_output=True, text=True, timeout=timeout)


def _reference(out: Path, seed: int, trials: int, extra: list[str], model: str = "ensemble") -> list[dict]:
    """The same run made by the launcher in this process."""
    launcher = LAUNCHERS["cartpole"]
    run = runner.main(launcher,
                   ["--model", model, "--seed", str(seed), "--trials", str(trials), *extra,
                    "--threads", "1", "--out", str(out), "--no-progress"])
    return read_trials(run / "trials.csv")


def _plan(flags: list[str]) -> list[plan.PlannedRun]:
    """What the sweep of ``flags`` plans."""
    return plan.plan_runs(sweep.parse_settings(flags).grid, sweep.PROG)


def _results(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def _sweep_run(runs_dir: Path, seed: int) -> Path:
    """The directory holding the sweep's finished cartpole run of ``seed``."""
    for run in sorted(runs_dir.iterdir()):
        argv = json.loads((run / rundir.COMPARE_ARGV).read_text())
        if argv[argv.index("--seed") + 1] == str(seed) and (run / "trials.csv").is_file():
            rows = read_trials(run / "trials.csv")
            if rows and int(rows[-1]["trial"]) == int(argv[argv.index("--trials") + 1]):
                return run
    raise AssertionError(f"no finished run of seed {seed} in {runs_dir}")


@pytest.mark.slow
def test_sweep_runs_equal_launcher_runs_and_compare_reuses_them(tmp_path, capsys):
    proc = _sweep(tmp_path / "sweep", "0,1", 1, TINY)
    assert proc.returncode == 0, proc.stderr
    assert "2 runs, 2 done (0 reused), 0 running, 0 queued, 0 failed" in proc.stdout
    runs_dir = tmp_path / "sweep" / "runs"
    assert len(list(runs_dir.iterdir())) == 2
    for seed in (0, 1):
        got = read_trials(_sweep_run(runs_dir, seed) / "trials.csv")
        assert [r["trial"] for r in got] == ["0", "1"]
        assert _results(got) == _results(_reference(tmp_path / "ref", seed, 1, TINY)), seed

    # Each task's table and curves over its finished runs, as compare writes them.
    summary = tmp_path / "sweep" / "cartpole" / "summary.md"
    assert f"cartpole: {summary}" in proc.stdout
    assert "| ensemble | 2 |" in summary.read_text()
    assert (summary.parent / "learning_curves.png").stat().st_size > 0

    # The table shows each run's latest trial and return.
    last = read_trials(_sweep_run(runs_dir, 1) / "trials.csv")[-1]
    assert f"1/1  {float(last['return']):>10.1f}" in proc.stdout

    # compare's own reuse rule accepts the sweep's runs: it reruns nothing.
    compare.main(["--env", "cartpole", "--models", "ensemble", "--seeds", "0,1", "--trials", "1",
                  "--threads", "1", "--out", str(tmp_path / "sweep"), "--", *TINY])
    assert capsys.readouterr().err.count("reusing") == 2
    assert len(list(runs_dir.iterdir())) == 2

    # A second sweep with the same command has nothing left to run.
    again = _sweep(tmp_path / "sweep", "0,1", 1, TINY)
    assert again.returncode == 0 and "2 done (2 reused)" in again.stdout, again.stderr


@pytest.mark.slow
def test_killed_sweep_restarts_to_the_same_results(tmp_path):
    trials, extra = 3, [*TINY[:1], "30", *TINY[2:]]  # 30-step episodes: time to catch it midway
    out = tmp_path / "sweep"
    cmd = [*SWEEP, "--envs", "cartpole", "--seeds", "0,1", "--trials", str(trials),
           "--refresh", "1", "--out", str(out), "--", *extra]
    # Its own process group holds the sweep and the local Ray it starts: killed together.
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    killed, deadline = None, time.time() + 120
    while killed is None and time.time() < deadline and proc.poll() is None:
        for ckpt in out.glob("runs/*/checkpoint.pt"):
            rows = read_trials(ckpt.parent / "trials.csv")
            if 2 <= len(rows) <= trials:  # trial 1 written, trial 3 not yet
                killed = ckpt.parent
                break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert killed is not None, "no run reached a checkpoint midway"
    assert len(read_trials(killed / "trials.csv")) <= trials  # it really was cut short

    restarted = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert restarted.returncode == 0, restarted.stderr
    assert "2 runs, 2 done" in restarted.stdout
    tag = json.loads((killed / rundir.COMPARE_ARGV).read_text())
    seed = int(tag[tag.index("--seed") + 1])
    assert _sweep_run(out / "runs", seed) == killed  # resumed in place, not started again
    for s in (0, 1):
        got = read_trials(_sweep_run(out / "runs", s) / "trials.csv")
        assert [r["trial"] for r in got] == ["0", "1", "2", "3"]
        assert _results(got) == _results(_reference(tmp_path / "ref", s, trials, extra)), s


@pytest.mark.slow
def test_failing_run_is_reported_and_the_others_finish(tmp_path):
    # Seed 0 left a run whose checkpoint cannot be read (a disk that filled up, a copy cut
    # short): the sweep resumes it and the launcher fails inside the run; seed 1 must finish.
    flags = ["--envs", "cartpole", "--seeds", "0,1", "--trials", "1", "--out", str(tmp_path),
             "--", *TINY]
    spec = next(s for s in _plan(flags) if s.seed == "0")
    run = tmp_path / "runs" / "cartpole-ensemble-tsinf-icem-fast-s0"
    run.mkdir(parents=True)
    (run / rundir.COMPARE_ARGV).write_text(json.dumps(list(spec.argv)))
    (run / "argv.json").write_text(json.dumps([*spec.argv, "--out", str(run.parent), "--no-progress"]))
    (run / "config.json").write_text(json.dumps(spec.config, indent=2))
    (run / "checkpoint.pt").write_bytes(b"cut short")

    proc = _sweep(tmp_path, "0,1", 1, TINY)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stdout.splitlines()
    assert "1 done (0 reused), 0 running, 0 queued, 1 failed" in proc.stdout
    failed = [line for line in lines if line.startswith("failed: ")]
    assert len(failed) == 1 and failed[0].startswith("failed: cartpole ensemble β=0 s0: "), failed
    reason, where = failed[0].removeprefix("failed: cartpole ensemble β=0 s0: ").split(" (in ")
    assert where == f"{run})"
    assert reason.endswith(f"{run / 'checkpoint.pt'}: not a readable checkpoint (not the zip "
                           "archive torch.save writes: cut short, or another file)")
    table_line = next(line for line in reversed(lines) if line.startswith("cartpole ensemble β=0 s0"))
    assert "failed" in table_line and table_line.endswith(reason)
    assert [r["trial"] for r in read_trials(_sweep_run(tmp_path / "runs", 1) / "trials.csv")] == ["0", "1"]


@pytest.mark.parametrize("flags, message", [
    (["--seeds", "0,x"], "--seeds: 'x' is not an integer"),
    (["--seeds", ","], "--seeds: ',' lists nothing"),
    (["--envs", "pong"], "--envs: 'pong' is not one of cartpole, custom, halfcheetah,"),
    (["--envs", "custom"], "python -m runs.custom: error: --env-id is required"),
    (["--models", "mlp"], "--models: model 'mlp' is not one of ensemble,"),
    (["--models", "ensemble,ensemble"], "--models lists 'ensemble' twice"),
    (["--epistemic-bonus", "nan"], "--epistemic-bonus: 'nan' must be finite"),
    (["--refresh", "0"], "--refresh: 0 must be > 0"),
    (["--preset", "slow"], "--preset: invalid choice: 'slow' (choose from"),
    (["--gpus-per-run", "1.5"], "1.5 must be 0, a fraction in (0, 1] or a whole number"),
    (["--gpus-per-run", "-1"], "--gpus-per-run: -1.0 must be >= 0"),
    (["--gpus-per-run", "0.25"], "needs --device cuda"),
    (["--horizon", "0"], "python -m runs.sweep: error: argument --horizon: 0 must be >= 1"),
    (["--", "--seed", "3"], "'--seed' after -- is set by the sweep"),
    (["--", "--horizon", "0"], "python -m runs.cartpole: error: argument --horizon"),
    # the launcher's own pre-check: 7 particles do not split over the ensemble's 5 members
    (["--", "--particles", "7"], "num_particles=7 must be a multiple of num_members=5"),
])
def test_bad_flags_are_one_line_and_exit_2(tmp_path, capsys, flags, message):
    assert message in usage_error(sweep.main, ["--out", str(tmp_path), *flags], capsys)
    assert not (tmp_path / "runs").exists()  # refused before anything was written


def test_a_run_is_the_same_run_but_where_it_ran_and_how_long():
    """Equal but the device; the trial count only where it is asked to be ignored."""
    saved = {"task": "cartpole", "env_id": "x", "seed": 1, "trials": 3, "device": "cuda"}
    assert reuse.same_run(saved, {**saved, "device": "cpu"})
    assert not reuse.same_run(saved, {**saved, "seed": 2})
    assert not reuse.same_run(saved, {**saved, "trials": 2})
    assert reuse.same_run(saved, {**saved, "trials": 2}, any_trials=True)
    assert not reuse.same_run(saved, {k: v for k, v in saved.items() if k != "seed"})


def test_launcher_flags_are_the_sweeps_own_and_reach_every_run():
    from runs.launch.flags import flag_keywords

    s = sweep.parse_settings(["--envs", "cartpole", "--seeds", "0", "--trials", "2",
                              "--population", "30", "--eval-every", "2", "--", "--horizon", "4"])
    assert s.grid.flags == ("--population", "30", "--horizon", "4") and s.grid.eval_every == 2
    [spec] = plan.plan_runs(s.grid, sweep.PROG)
    assert spec.config["planner"]["cem"]["population"] == 30 and spec.config["eval_every"] == 2
    assert spec.config["planner"]["horizon"] == 4
    helps = {a.option_strings[0]: a.help for a in sweep.build_parser()._actions if a.option_strings}
    assert helps["--preset"] == flag_keywords()["--preset"]["help"]
    assert helps["--population"] == flag_keywords()["--population"]["help"]
    assert "--threads" not in helps and "--resume" not in helps  # the sweep's to set


def test_the_runs_command_lines_are_those_of_the_runs_already_on_disk():
    """The command lines (compare_argv.json, argv.json) that existing sweeps launched: a plan
    builds the same ones, and compare's for the same run (``--eval-every`` is the sweep's own
    flag, as compare's, placed where compare puts it; a tag written with it among the launcher
    flags is the same run, found by its settings). Without --trials each task's preset count
    is written out (paper: cartpole 50, mountain car 30)."""
    s = sweep.parse_settings(["--envs", "cartpole,mountain_car", "--epistemic-bonus", "0,0.25",
                              "--seeds", "1", "--cpus-per-run", "2", "--preset", "paper",
                              "--population", "30", "--eval-every", "2", "--", "--horizon", "4"])
    flags = ["--population", "30", "--horizon", "4"]
    head = ["--model", "ensemble", "--seed", "1", "--preset", "paper", "--trials"]
    tail = ["--eval-every", "2", "--threads", "2"]
    runs = plan.plan_runs(s.grid, sweep.PROG)
    planned = [list(spec.argv) for spec in runs]
    assert planned == [
        ["--env", "cartpole", *head, "50", *flags, *tail],
        ["--env", "cartpole", *head, "50", *flags, "--epistemic-bonus", "0.25", *tail],
        ["--env", "mountain_car", *head, "30", *flags, *tail],
        ["--env", "mountain_car", *head, "30", *flags, "--epistemic-bonus", "0.25", *tail],
    ]
    on_disk = ["--env", "cartpole", *head, "50", "--population", "30", "--eval-every", "2",
               "--horizon", "4", "--threads", "2"]  # as sweeps wrote it before
    assert reuse.same_run(resolve(LAUNCHERS["cartpole"], on_disk).config(), runs[0].config)
    assert [spec.trials for spec in runs] == [50, 50, 30, 30]


def test_the_workers_keep_xla_to_the_runs_cpus():
    assert ray_runs.worker_env("epinet", 2, 0.0) == {
        "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false",
        "OMP_NUM_THREADS": "2"}
    assert ray_runs.worker_env("epinets", 1, 0.5)["XLA_PYTHON_CLIENT_PREALLOCATE"] == "false"
    # a torch-only model never loads XLA: its workers' environment leaves it alone
    assert ray_runs.worker_env("ensemble", 2, 0.5) == {"OMP_NUM_THREADS": "2"}


def test_a_sweep_runs_a_custom_env_as_runs_custom_does(tmp_path):
    """``--envs custom`` with the env and reward after ``--``: the run is planned for
    runs.custom's launcher and the Ray task's body (called here without Ray) runs it into the
    run directory runs.custom itself writes, with the same trials."""
    custom = ["--env-id", "Pendulum-v1", "--reward", "runs.examples.pendulum:pendulum_reward"]
    s = sweep.parse_settings(["--envs", "custom", "--seeds", "0", "--trials", "1", "--", *custom,
                              *TINY])
    [spec] = plan.plan_runs(s.grid, sweep.PROG)
    assert (spec.env, spec.config["task"]) == ("custom", "custom_pendulum_v1")
    run = Path(ray_runs.execute_run(spec, str(tmp_path / "runs"), 1))
    assert run.name == "custom_pendulum_v1-ensemble-tsinf-fast-pop20-h5-len10-s0"
    ref = subprocess.run([sys.executable, "-m", "runs.custom", *custom, *TINY, "--trials", "1",
                          "--threads", "1", "--no-progress", "--out", str(tmp_path / "ref")],
                         capture_output=True, text=True, timeout=300)
    assert ref.returncode == 0, ref.stderr
    assert _results(read_trials(run / "trials.csv")) == _results(
        read_trials(tmp_path / "ref" / run.name / "trials.csv"))
