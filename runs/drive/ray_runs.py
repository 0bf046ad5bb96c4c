"""The sweep's runs as Ray tasks: each task's body, the workers' environment, the wait for the
tasks with a progress table, and one line per failed run."""
from __future__ import annotations

import contextlib
import io
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from runs.drive.plan import PlannedRun
from runs.drive.reuse import run_configs, run_or_reuse, same_run, trial_rows
from runs.launch.models import model_entry
from runs.rundir.names import COMPARE_ARGV, TRIALS

MAX_RETRIES = 2
"""Ray reruns a task whose worker or node died (not one that raised); the rerun resumes from the
run's checkpoint, because the task looks for it itself."""


@dataclass
class RunState:
    """Where one run stands, as the progress table shows it."""

    run: PlannedRun
    state: str = "queued"
    """queued, running, done, reused or failed."""
    run_dir: Path | None = None
    error: str | None = None


class RunFailed(Exception):
    """A run stopped with an error; the message is one line."""


class _Tail(io.TextIOBase):
    """A stderr that passes text on and keeps its end: argparse's error is its last line."""

    def __init__(self, stream) -> None:
        self.stream, self.text = stream, ""

    def write(self, s: str) -> int:
        self.stream.write(s)
        self.text = (self.text + s)[-4000:]
        return len(s)

    def flush(self) -> None:
        self.stream.flush()

    def last_line(self) -> str:
        lines = [line for line in self.text.splitlines() if line.strip()]
        return lines[-1] if lines else ""


def execute_run(run: PlannedRun, runs_dir: str, threads: int) -> str:
    """One run, as a Ray task's body (:func:`runs.drive.reuse.run_or_reuse`, as compare runs
    it): resume the run's checkpoint if it has one, else start it; returns the run directory.
    Raises ``RunFailed`` with a one-line reason."""
    # A Ray worker is reused across tasks and may keep another task's thread count.
    torch.set_num_threads(threads)
    tail = _Tail(sys.stderr)
    try:
        # looked for here, not in the driver, so Ray's rerun after a lost worker resumes too
        with contextlib.redirect_stderr(tail), contextlib.redirect_stdout(io.StringIO()):
            run_dir = run_or_reuse(run, Path(runs_dir), run.label)
    except SystemExit as err:  # the launcher's one-line flag errors (exit 2), Ctrl-C (130)
        raise RunFailed(tail.last_line() or f"exit code {err.code}") from None
    except Exception as err:  # noqa: BLE001 - any error of the run is reported, not fatal
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        raise RunFailed(f"{type(err).__name__}: {first}".rstrip(": ")) from None
    return str(run_dir)


def worker_env(model: str, cpus_per_run: int, gpus_per_run: float) -> dict[str, str]:
    """Environment of the Ray workers that run ``model``, set before jax or torch is imported
    there: the model's policy on a machine that runs share
    (:meth:`runs.launch.models.ModelEntry.worker_env`), so that the runs on one node never
    oversubscribe it (torch alone uses the run's CPUs)."""
    return model_entry(model).worker_env(cpus_per_run, gpus_per_run > 0)


def local_cpus() -> int:
    """Cores this process may use (a SLURM or cgroup allocation can be fewer than the machine's)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def start_ray(address: str | None) -> None:
    """Join the Ray cluster at ``address``, or with None start a Ray on this machine with one
    CPU slot per core."""
    import ray  # loaded only when a sweep has runs left: one of finished runs needs no Ray

    if address is not None:
        ray.init(address=address, log_to_driver=False)
    else:
        # address="local": never attach to some other cluster found on this machine
        ray.init(address="local", num_cpus=local_cpus(), include_dashboard=False,
                 log_to_driver=False)
    # Ray keeps its logs and session files outside the sweep's directory: say where
    ctx = ray.get_runtime_context()
    print(f"note: Ray writes its logs and session files to {ctx.get_temp_dir()} "
          f"({ctx.get_session_name()}; RAY_TMPDIR moves them)", file=sys.stderr)


def check_fits(cpus_per_run: int, gpus_per_run: float) -> str | None:
    """Why no node of the cluster can ever run one of the sweep's tasks, or None."""
    import ray  # only called once start_ray has loaded it

    nodes = [n["Resources"] for n in ray.nodes() if n.get("Alive")]
    if any(r.get("CPU", 0) >= cpus_per_run and r.get("GPU", 0) >= gpus_per_run for r in nodes):
        return None
    have = ", ".join(f"{r.get('CPU', 0):g} CPU {r.get('GPU', 0):g} GPU" for r in nodes) or "no nodes"
    return (f"no Ray node has {cpus_per_run} CPU and {gpus_per_run:g} GPU for a run "
            f"(nodes: {have})")


def _refresh(states: list[RunState], runs_dir: Path, started: float) -> None:
    """Find the directories of runs still in flight (by their settings); a tag written since
    the sweep started means the run's task has begun."""
    found = run_configs(runs_dir)
    for st in states:
        if st.state not in ("queued", "running"):
            continue
        dirs = [d for d, saved in found if same_run(saved, st.run.config)]
        if not dirs:
            continue
        # several: stale starts killed before a checkpoint; the latest written is live
        st.run_dir = max(dirs, key=lambda d: _mtime(d / TRIALS, d / COMPARE_ARGV))
        if _mtime(st.run_dir / COMPARE_ARGV) >= started:
            st.state = "running"


def _mtime(*paths: Path) -> float:
    for path in paths:
        try:
            return path.stat().st_mtime
        except OSError:
            continue
    return 0.0


def format_table(states: list[RunState], elapsed_s: float) -> str:
    """The progress table: counts, then a line per run (latest trial and return from its
    ``trials.csv``; the error for a failed run)."""
    counts = {k: sum(st.state == k for st in states)
              for k in ("done", "reused", "running", "queued", "failed")}
    head = (f"sweep {elapsed_s:.0f} s: {len(states)} runs, {counts['done'] + counts['reused']} done "
            f"({counts['reused']} reused), {counts['running']} running, {counts['queued']} queued, "
            f"{counts['failed']} failed")
    width = max(len(st.run.label) for st in states)
    lines = [head, f"{'run':<{width}}  {'state':<7}  {'trial':>7}  {'return':>10}  directory or error"]
    for st in states:
        rows = trial_rows(st.run_dir) if st.run_dir is not None else []
        trial = f"{rows[-1]['trial']}/{st.run.trials}" if rows else "-"
        ret = f"{float(rows[-1]['return']):.1f}" if rows and rows[-1]["return"] else "-"
        where = st.error if st.state == "failed" else (st.run_dir.name if st.run_dir else "")
        lines.append(f"{st.run.label:<{width}}  {st.state:<7}  {trial:>7}  {ret:>10}  {where}")
    return "\n".join(lines)


def _error_line(err: Exception) -> str:
    """One line for a failed Ray task: the run's own reason, or Ray's (a lost worker or node)."""
    cause = getattr(err, "cause", None)
    if isinstance(cause, RunFailed):
        return str(cause)
    text = str(cause if cause is not None else err).strip()
    return f"{type(err).__name__}: {text.splitlines()[0] if text else ''}".rstrip(": ")


@dataclass(frozen=True)
class RayOptions:
    """How the sweep's runs are put on Ray."""

    cpus_per_run: int
    """Ray CPUs reserved per run, and its torch, OpenMP and XLA thread count."""
    gpus_per_run: float
    """Ray GPUs reserved per run; a fraction shares one GPU (Ray does not cap memory)."""
    address: str | None
    """Ray cluster to join (``auto`` or ``HOST:PORT``); None starts a local Ray."""
    refresh_s: float
    """Seconds between progress tables."""


def run_on_ray(states: list[RunState], runs_dir: Path, started: float, t0: float,
               ray_options: RayOptions) -> int | None:
    """Run the queued ``states`` as Ray tasks, printing the table of all ``states`` every
    ``refresh_s`` (elapsed time from ``t0``; ``started``: the sweep's start on the runs' clock);
    each ends done or failed. None when all were run; 2 if no Ray node can hold a run, 130 on
    Ctrl-C."""
    import ray  # loaded only when a sweep has runs left: one of finished runs needs no Ray

    o = ray_options
    start_ray(o.address)
    try:
        reason = check_fits(o.cpus_per_run, o.gpus_per_run)
        if reason is not None:
            print(f"python -m runs.sweep: error: {reason}", file=sys.stderr)
            return 2
        remote = ray.remote(execute_run)
        # one task kind per model: a worker's environment is its model's (set at its start)
        tasks = {model: remote.options(
            num_cpus=o.cpus_per_run, num_gpus=o.gpus_per_run, max_retries=MAX_RETRIES,
            runtime_env={"env_vars": worker_env(model, o.cpus_per_run, o.gpus_per_run)})
            for model in sorted({st.run.model for st in states})}
        pending = {tasks[st.run.model].remote(st.run, str(runs_dir), o.cpus_per_run): st
                   for st in states if st.state == "queued"}
        next_print = 0.0
        while pending:
            wait_s = max(0.0, next_print - time.perf_counter())
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=wait_s)
            for ref in ready:
                st = pending.pop(ref)
                try:
                    st.run_dir, st.state = Path(ray.get(ref)), "done"
                except ray.exceptions.RayError as err:
                    st.state, st.error = "failed", _error_line(err)
            if time.perf_counter() >= next_print and pending:
                _refresh(states, runs_dir, started)
                print(format_table(states, time.perf_counter() - t0) + "\n", flush=True)
                next_print = time.perf_counter() + o.refresh_s
    except KeyboardInterrupt:
        print("interrupted: rerun the same command to skip the finished runs and resume "
              "the others", file=sys.stderr)
        return 130
    finally:
        ray.shutdown()  # a local Ray goes with it, and with the driver the tasks it owns
    return None
