"""``python -m runs.sweep``: every (task, model, bonus, seed) as one Ray task, on one machine or
a cluster.

Each run writes the run directory its launcher writes, under ``--out/runs``, tagged with
``compare_argv.json`` as ``runs.compare`` tags its runs, so compare and the results tools read
the sweep's runs unchanged. The launchers' flags (``--population``, ``--horizon``, ...) go to
every run, as its own or after ``--``. Restarting a killed sweep with the same command skips the
finished runs and resumes the others from their ``checkpoint.pt``; a run that fails is reported
and the others go on. At the end, each task gets compare's table and learning curves of its
finished runs in ``--out/<task>/``.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import torch

from runs.argtypes import CleanParser, positive_int
from runs.drive import compare, summary
from runs.drive.compare import (
    TAG,
    _trial_rows,
    add_launcher_flags,
    canonical_argv,
    find_finished_run,
    find_resumable_run,
    launcher_argv,
    remove_stale_starts,
    tagged_runs,
)
from runs.launch import runner
from runs.launch.flags import add_flag
from runs.launch.launchers import LAUNCHERS
from runs.launch.models import MODELS
from runs.rundir import TRIALS

SWEEP_RECORD = "sweep.json"
"""``--out/sweep.json``: the sweep's own command line, rewritten at every start; its mtime is
the start time the table's running/queued split is measured against (the same clock as the
run directories' files, even when the driver runs on another machine)."""
OWNED_FLAGS = ("--env", "--model", "--seed", "--preset", "--trials", "--epistemic-bonus",
               "--out", "--threads", "--resume", "--no-progress")
"""Launcher flags the sweep sets itself; after ``--`` they would silently override its own."""
MAX_RETRIES = 2
"""Ray reruns a task whose worker or node died (not one that raised); the rerun resumes from the
run's checkpoint, because the task looks for it itself."""


@dataclass(frozen=True)
class SweepSettings:
    """What one ``python -m runs.sweep`` command asks for."""

    envs: tuple[str, ...]
    """Task names (a launcher's ``--env`` value); each runs with every model, bonus and seed."""
    models: tuple[str, ...]
    """Dynamics models, from ``runs.launch.MODELS``."""
    bonuses: tuple[str, ...]
    """``--epistemic-bonus`` values as typed: they go into each run's command line verbatim,
    as compare passes them, so compare's reuse rule matches the sweep's runs."""
    seeds: tuple[str, ...]
    """Seeds as typed (non-negative integers)."""
    preset: str
    """``fast`` or ``paper``."""
    trials: int | None
    """MPC trials per run; None takes each task's preset value."""
    cpus_per_run: int
    """Ray CPUs reserved per run, and its torch, OpenMP and XLA thread count."""
    gpus_per_run: float
    """Ray GPUs reserved per run; a fraction shares one GPU (Ray does not cap memory)."""
    address: str | None
    """Ray cluster to join (``auto`` or ``HOST:PORT``); None starts a local Ray."""
    out: Path
    """Sweep directory: runs go in ``out/runs``."""
    extra: tuple[str, ...]
    """Launcher flags passed to every run: those given as the sweep's own, then those after
    ``--``."""
    refresh_s: float = 5.0
    """Seconds between progress tables."""


@dataclass(frozen=True)
class RunSpec:
    """One (task, model, bonus, seed) run of the sweep."""

    env: str
    model: str
    bonus: str
    seed: str
    launcher: str
    """Key of ``runs.launch.launchers.LAUNCHERS`` that accepts ``env``."""
    argv: tuple[str, ...]
    """The launcher command line, shaped as compare builds it (written to ``compare_argv.json``);
    ``--out`` and ``--no-progress`` are added only when the run is launched."""
    trials: int
    """MPC trials, so a finished run has ``trials + 1`` rows (trial 0 is the random rollout)."""
    settings: dict = field(compare=False, hash=False)
    """The resolved ``config.json`` the run must have to be reused or resumed."""

    @property
    def label(self) -> str:
        return f"{self.env} {self.model} β={self.bonus} s{self.seed}"


@dataclass
class RunState:
    """Where one run stands, as the progress table shows it."""

    spec: RunSpec
    state: str = "queued"
    """queued, running, done, reused or failed."""
    run_dir: Path | None = None
    error: str | None = None


class RunFailed(Exception):
    """A run stopped with an error; the message is one line."""


def _csv(text: str) -> list[str]:
    return [t for t in text.split(",") if t]


def _gpus(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    # Ray takes fractions of one GPU or whole GPUs, nothing in between (1.5 is refused)
    if not (value >= 0 and math.isfinite(value)) or (value > 1 and not value.is_integer()):
        raise argparse.ArgumentTypeError(f"{text} must be 0, a fraction in (0, 1] or a whole number")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text} must be > 0")
    return value


def build_parser() -> CleanParser:
    """The sweep's flags."""
    p = CleanParser(prog="python -m runs.sweep", description="Run every (task, model, "
                        "bonus, seed) as one Ray task, on this machine or a Ray cluster; a "
                        "restart skips finished runs and resumes the others.")
    p.add_argument("--envs", type=_csv, default=["cartpole"],
                   help="comma-separated task names, from any launcher (default: cartpole)")
    p.add_argument("--models", type=_csv, default=["ensemble"],
                   help=f"comma-separated, from: {', '.join(MODELS)} (default: ensemble)")
    p.add_argument("--epistemic-bonus", type=_csv, default=["0"], metavar="BETAS",
                   help="comma-separated BETA values; every model runs with each (default: 0)")
    p.add_argument("--seeds", type=_csv, default=["0", "1", "2"], help="default: 0,1,2")
    add_flag(p, "--preset")
    p.add_argument("--trials", type=positive_int, default=None,
                   help="MPC trials per run (default: each task's preset)")
    p.add_argument("--cpus-per-run", type=positive_int, default=1, metavar="C",
                   help="CPUs Ray reserves per run; also its torch/OpenMP/XLA threads (default: 1)")
    p.add_argument("--gpus-per-run", type=_gpus, default=0.0, metavar="G",
                   help="GPUs Ray reserves per run, e.g. 0.25 puts four runs on a GPU (GPU memory "
                   "is not divided); needs --device cuda (default: 0)")
    p.add_argument("--address", default=None,
                   help="join a running Ray cluster: auto or HOST:PORT (default: start Ray here "
                   "with all of this machine's cores)")
    p.add_argument("--out", type=Path, default=Path("results/sweep"),
                   help="sweep directory; runs go in OUT/runs (default: %(default)s)")
    p.add_argument("--refresh", type=_positive_float, default=5.0, metavar="S",
                   help="seconds between progress tables (default: %(default)s)")
    p.add_argument("extra", nargs="*", help="further launcher flags after --, passed to every run")
    p.set_defaults(launcher_flags=add_launcher_flags(p, OWNED_FLAGS))
    return p


def parse_settings(argv: Sequence[str] | None) -> SweepSettings:
    """Parse and check the sweep's flags; bad ones exit 2 with one line."""
    p = build_parser()
    a = p.parse_args(argv)
    known = {env for launcher in LAUNCHERS.values() for env in launcher.envs}
    for flag, values in (("--envs", a.envs), ("--models", a.models),
                         ("--epistemic-bonus", a.epistemic_bonus), ("--seeds", a.seeds)):
        if not values:
            p.error(f"{flag} lists nothing")
        dup = next((v for v in values if values.count(v) > 1), None)
        if dup is not None:
            p.error(f"{flag} lists '{dup}' twice")
    for env in a.envs:
        if env not in known:
            p.error(f"--envs: '{env}' is not one of {', '.join(sorted(known))}")
    for m in a.models:
        if m not in MODELS:
            p.error(f"--models: '{m}' is not one of {', '.join(MODELS)}")
    for s in a.seeds:
        if not s.isdigit():
            p.error(f"--seeds: '{s}' is not a non-negative integer")
    for b in a.epistemic_bonus:
        try:
            ok = math.isfinite(float(b))
        except ValueError:
            ok = False
        if not ok:
            p.error(f"--epistemic-bonus: '{b}' is not a finite number")
    for tok in a.extra:
        if tok.split("=")[0] in OWNED_FLAGS:
            p.error(f"'{tok.split('=')[0]}' after -- is set by the sweep; use the sweep's own flags")
    extra = [*launcher_argv(a, a.launcher_flags), *a.extra]
    cuda = _extra_value(extra, "--device") == "cuda"
    if a.gpus_per_run > 0 and not cuda:
        p.error("--gpus-per-run > 0 needs --device cuda (the runs would not use the GPU)")
    if cuda and a.gpus_per_run == 0:
        p.error("'--device cuda' needs --gpus-per-run > 0 (Ray hides GPUs from tasks that reserve none)")
    return SweepSettings(envs=tuple(a.envs), models=tuple(a.models), bonuses=tuple(a.epistemic_bonus),
                         seeds=tuple(a.seeds), preset=a.preset, trials=a.trials,
                         cpus_per_run=a.cpus_per_run, gpus_per_run=a.gpus_per_run,
                         address=a.address, out=a.out, extra=tuple(extra), refresh_s=a.refresh)


def _extra_value(extra: Sequence[str], flag: str) -> str | None:
    """The value given to ``flag`` in ``extra`` (last one wins, as in argparse)."""
    value = None
    for i, tok in enumerate(extra):
        if tok == flag and i + 1 < len(extra):
            value = extra[i + 1]
        elif tok.startswith(flag + "="):
            value = tok.split("=", 1)[1]
    return value


def run_argv(s: SweepSettings, env: str, model: str, bonus: str, seed: str, trials: int) -> list[str]:
    """A run's command line in compare's order, so ``runs.compare --threads C`` with the same
    flags reuses the sweep's runs."""
    argv = ["--env", env, "--model", model, "--seed", seed, "--preset", s.preset,
            "--trials", str(trials), *s.extra]
    if float(bonus):
        argv += ["--epistemic-bonus", bonus]
    return argv + ["--threads", str(s.cpus_per_run)]


def plan_runs(s: SweepSettings) -> list[RunSpec]:
    """Every run of the sweep with its resolved settings; a flag that no launcher accepts exits 2
    here, with the launcher's one-line error, before anything starts."""
    specs = []
    for env in s.envs:
        name = next(k for k, launcher in LAUNCHERS.items() if env in launcher.envs)
        l = LAUNCHERS[name]
        for model, bonus, seed in itertools.product(s.models, s.bonuses, s.seeds):
            trials = s.trials
            if trials is None:  # the preset's count, written out so the tag says it
                probe = ["--env", env, "--model", model, "--preset", s.preset, *s.extra]
                trials = runner.resolved_settings(l.prog, l.envs, l.default_env, probe)["trials"]
            argv = run_argv(s, env, model, bonus, seed, trials)
            settings = runner.resolved_settings(l.prog, l.envs, l.default_env, argv)
            specs.append(RunSpec(env, model, bonus, seed, name, tuple(argv), trials, settings))
    return specs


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


def execute_run(spec: RunSpec, runs_dir: str, threads: int) -> str:
    """One run, as a Ray task's body: resume the run's checkpoint if it has one, else start it;
    returns the run directory. Raises ``RunFailed`` with a one-line reason."""
    # A Ray worker is reused across tasks and may keep another task's thread count.
    torch.set_num_threads(threads)
    l = LAUNCHERS[spec.launcher]
    runs = Path(runs_dir)
    # Looked for here, not in the driver, so Ray's rerun after a lost worker resumes too.
    partial = find_resumable_run(runs, spec.argv, spec.settings)
    if partial is None:
        for run in remove_stale_starts(runs, spec.argv):
            print(f"removed {run}: started and killed before its first checkpoint", file=sys.stderr)
    argv = (["--resume", str(partial), "--no-progress"] if partial is not None
            else [*spec.argv, "--out", str(runs), "--no-progress"])
    tag = lambda d: (d / TAG).write_text(json.dumps(list(spec.argv)))  # noqa: E731
    tail = _Tail(sys.stderr)
    try:
        with contextlib.redirect_stderr(tail), contextlib.redirect_stdout(io.StringIO()):
            run_dir = runner.main(l.prog, l.envs, l.default_env, argv, on_start=tag)
    except SystemExit as err:  # the launcher's one-line flag errors (exit 2), Ctrl-C (130)
        raise RunFailed(tail.last_line() or f"exit code {err.code}") from None
    except Exception as err:  # noqa: BLE001 - any error of the run is reported, not fatal
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        raise RunFailed(f"{type(err).__name__}: {first}".rstrip(": ")) from None
    return str(run_dir)


def worker_env(s: SweepSettings) -> dict[str, str]:
    """Environment of the Ray workers, set before jax or torch is imported there."""
    c = s.cpus_per_run
    env = {
        # XLA ignores OMP_NUM_THREADS and sizes its pool from the machine, not the task
        "XLA_FLAGS": f"--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads={c}",
        "OMP_NUM_THREADS": str(c),
    }
    if s.gpus_per_run > 0:
        # JAX would take 75% of the GPU at import; Ray's fractions share a GPU, not its memory
        env["XLA_PYTHON_CLIENT_PREALLOCATE"] = "false"
    return env


def local_cpus() -> int:
    """Cores this process may use (a SLURM or cgroup allocation can be fewer than the machine's)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def start_ray(s: SweepSettings) -> None:
    """Join ``s.address``, or start a Ray on this machine with one CPU slot per core."""
    import ray

    if s.address is not None:
        ray.init(address=s.address, log_to_driver=False)
    else:
        # address="local": never attach to some other cluster found on this machine
        ray.init(address="local", num_cpus=local_cpus(), include_dashboard=False,
                 log_to_driver=False)
    # Ray keeps its logs and session files outside the sweep's directory: say where
    ctx = ray.get_runtime_context()
    print(f"note: Ray writes its logs and session files to {ctx.get_temp_dir()} "
          f"({ctx.get_session_name()}; RAY_TMPDIR moves them)", file=sys.stderr)


def check_fits(s: SweepSettings) -> str | None:
    """Why no node of the cluster can ever run one of the sweep's tasks, or None."""
    import ray

    nodes = [n["Resources"] for n in ray.nodes() if n.get("Alive")]
    if any(r.get("CPU", 0) >= s.cpus_per_run and r.get("GPU", 0) >= s.gpus_per_run for r in nodes):
        return None
    have = ", ".join(f"{r.get('CPU', 0):g} CPU {r.get('GPU', 0):g} GPU" for r in nodes) or "no nodes"
    return (f"no Ray node has {s.cpus_per_run} CPU and {s.gpus_per_run:g} GPU for a run "
            f"(nodes: {have})")


def _refresh(states: list[RunState], runs_dir: Path, started: float) -> None:
    """Find the directories of runs still in flight; a tag written since the sweep started
    means the run's task has begun."""
    tagged = tagged_runs(runs_dir)
    for st in states:
        if st.state not in ("queued", "running"):
            continue
        dirs = tagged.get(canonical_argv(st.spec.argv), [])
        if not dirs:
            continue
        # several: stale starts killed before a checkpoint; the latest written is live
        st.run_dir = max(dirs, key=lambda d: _mtime(d / TRIALS, d / TAG))
        if _mtime(st.run_dir / TAG) >= started:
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
    width = max(len(st.spec.label) for st in states)
    lines = [head, f"{'run':<{width}}  {'state':<7}  {'trial':>7}  {'return':>10}  directory or error"]
    for st in states:
        rows = _trial_rows(st.run_dir) if st.run_dir is not None else []
        trial = f"{rows[-1]['trial']}/{st.spec.trials}" if rows else "-"
        ret = f"{float(rows[-1]['return']):.1f}" if rows and rows[-1]["return"] else "-"
        where = st.error if st.state == "failed" else (st.run_dir.name if st.run_dir else "")
        lines.append(f"{st.spec.label:<{width}}  {st.state:<7}  {trial:>7}  {ret:>10}  {where}")
    return "\n".join(lines)


def _error_line(err: Exception) -> str:
    """One line for a failed Ray task: the run's own reason, or Ray's (a lost worker or node)."""
    cause = getattr(err, "cause", None)
    if isinstance(cause, RunFailed):
        return str(cause)
    text = str(cause if cause is not None else err).strip()
    return f"{type(err).__name__}: {text.splitlines()[0] if text else ''}".rstrip(": ")


def write_summaries(s: SweepSettings, states: list[RunState], out: Path) -> dict[str, Path]:
    """Per task, compare's table and learning curves of the finished runs, in ``out/<task>/``
    (``summary.csv``, ``summary.md``, ``learning_curves.png``); rows by model, and by bonus
    when several are swept. Returns the ``summary.md`` written per task."""
    written = {}
    for env in s.envs:
        runs: dict[str, list[Path]] = {}
        for st in states:
            if st.spec.env == env and st.state in ("done", "reused") and st.run_dir is not None:
                label = st.spec.model if len(s.bonuses) == 1 else f"{st.spec.model} β={st.spec.bonus}"
                runs.setdefault(label, []).append(st.run_dir)
        if not runs:
            continue
        where = out / env
        where.mkdir(parents=True, exist_ok=True)
        target = compare.TARGETS.get(env, float("inf"))
        summary.write_tables(where, [summary.summary_values(m, dirs, target)
                                      for m, dirs in runs.items()])
        summary.plot_curves(where, runs, f"{env} ({s.preset} preset)")
        written[env] = where / "summary.md"
    return written


def run_sweep(s: SweepSettings, argv: Sequence[str]) -> int:
    """Run the sweep to the end; 0 if every run finished, 1 if any failed."""
    specs = plan_runs(s)
    out = s.out.resolve()  # workers may run elsewhere: they get absolute paths
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    record = out / SWEEP_RECORD
    record.write_text(json.dumps({"argv": list(argv)}) + "\n")
    started = record.stat().st_mtime
    states = [RunState(spec) for spec in specs]
    for st in states:
        done = find_finished_run(runs_dir, list(st.spec.argv), st.spec.trials, st.spec.settings)
        if done is not None:
            st.state, st.run_dir = "reused", done
    t0 = time.perf_counter()
    todo = [st for st in states if st.state == "queued"]
    if todo:
        import ray

        start_ray(s)
        try:
            reason = check_fits(s)
            if reason is not None:
                print(f"python -m runs.sweep: error: {reason}", file=sys.stderr)
                return 2
            task = ray.remote(execute_run).options(
                num_cpus=s.cpus_per_run, num_gpus=s.gpus_per_run, max_retries=MAX_RETRIES,
                runtime_env={"env_vars": worker_env(s)})
            pending = {task.remote(st.spec, str(runs_dir), s.cpus_per_run): st for st in todo}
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
                    next_print = time.perf_counter() + s.refresh_s
        except KeyboardInterrupt:
            print("interrupted: rerun the same command to skip the finished runs and resume "
                  "the others", file=sys.stderr)
            return 130
        finally:
            ray.shutdown()  # a local Ray goes with it, and with the driver the tasks it owns
    print(format_table(states, time.perf_counter() - t0), flush=True)
    for env, path in write_summaries(s, states, out).items():
        print(f"{env}: {path}")
    failed = [st for st in states if st.state == "failed"]
    for st in failed:
        where = f" (in {st.run_dir})" if st.run_dir is not None else ""
        print(f"failed: {st.spec.label}: {st.error}{where}")
    print(f"runs: {runs_dir}")
    return 1 if failed else 0


def main(argv: Sequence[str] | None = None) -> int:
    given = list(sys.argv[1:] if argv is None else argv)
    return run_sweep(parse_settings(given), given)

