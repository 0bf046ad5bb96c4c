"""``python -m runs.sweep``: every (task, model, bonus, seed) as one Ray task, on one machine or
a cluster.

Each run writes the run directory its launcher writes, under ``--out/runs``, planned and found
again by its settings as ``runs.compare`` plans and finds its own (:mod:`runs.drive.plan`,
:mod:`runs.drive.reuse`), so compare and the results tools read the sweep's runs unchanged.
The launchers' flags (``--population``, ``--horizon``, ...) go to
every run, as its own or after ``--``, but those it sets for each run itself
(:data:`runs.drive.plan.OWNED_FLAGS`), which it refuses after ``--``. Restarting a killed
sweep with the same command skips the finished runs and resumes the others from their
``checkpoint.pt``; a run that fails is reported and the others go on. At the end, each task
gets compare's table and learning curves of its finished runs in ``--out/<task>/``.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from runs.argtypes import (
    ToolParser,
    csv_of,
    nonnegative_float,
    one_of,
    positive_float,
    positive_int,
)
from runs.drive.plan import (
    RunGrid,
    add_grid_options,
    add_launcher_flags,
    flag_value,
    grid_from_args,
    plan_runs,
    write_summary,
)
from runs.drive.ray_runs import RayOptions, RunState, format_table, run_on_ray
from runs.drive.reuse import find_finished_run
from runs.launch.owners import ENV_NAMES

PROG = "python -m runs.sweep"
SWEEP_RECORD = "sweep.json"
"""``--out/sweep.json``: the sweep's own command line, rewritten at every start; its mtime is
the start time the table's running/queued split is measured against (the same clock as the
run directories' files, even when the driver runs on another machine)."""
TASK_NAMES = tuple(sorted(ENV_NAMES))
"""What ``--envs`` takes: the tasks of every launcher, and ``custom`` (``runs.custom``'s env,
named after ``--`` by ``--env-id`` and ``--reward``)."""
SWEEP_OPTIONS = {"--env": "use --envs",
                 "--threads": "use --cpus-per-run (also each run's torch threads)"}
"""What to give the sweep instead of the launcher flags of :data:`runs.drive.plan.OWNED_FLAGS`
that its own options set under another name."""


@dataclass(frozen=True)
class SweepSettings:
    """What one ``python -m runs.sweep`` command asks for."""

    grid: RunGrid
    """The runs: every task with every model, bonus and seed; each run's threads are its Ray
    CPUs."""
    ray: RayOptions
    """How the runs are put on Ray."""
    out: Path
    """Sweep directory: runs go in ``out/runs``."""
    target: float | None = None
    """Return counted as reached in each task's table; None: the task's."""


def ray_gpus(text: str) -> float:
    """An argparse type: GPUs per Ray task. Ray takes fractions of one GPU or whole GPUs,
    nothing in between (1.5 is refused)."""
    value = nonnegative_float(text)
    if not math.isfinite(value) or (value > 1 and not value.is_integer()):
        raise argparse.ArgumentTypeError(f"{text} must be 0, a fraction in (0, 1] or a whole number")
    return value


def build_parser() -> ToolParser:
    """The sweep's flags."""
    p = ToolParser(prog=PROG, description="Run every (task, model, "
                        "bonus, seed) as one Ray task, on this machine or a Ray cluster; a "
                        "restart skips finished runs and resumes the others.")
    p.add_argument("--envs", type=csv_of(one_of(TASK_NAMES)), default=["cartpole"],
                   help=f"comma-separated, from: {', '.join(TASK_NAMES)}; custom is runs.custom's "
                   "env (then --env-id ID --reward M:F after --) (default: cartpole)")
    add_grid_options(p)
    p.add_argument("--cpus-per-run", type=positive_int, default=1, metavar="C",
                   help="CPUs Ray reserves per run; also its torch/OpenMP/XLA threads (default: 1)")
    p.add_argument("--gpus-per-run", type=ray_gpus, default=0.0, metavar="G",
                   help="GPUs Ray reserves per run, e.g. 0.25 puts four runs on a GPU (GPU memory "
                   "is not divided); needs --device cuda (default: 0)")
    p.add_argument("--address", default=None,
                   help="join a running Ray cluster: auto or HOST:PORT (default: start Ray here "
                   "with all of this machine's cores)")
    p.add_out("--out", kind="dir", default=Path("results/sweep"),
              help="sweep directory; runs go in OUT/runs (default: %(default)s)")
    p.add_argument("--refresh", type=positive_float, default=5.0, metavar="S",
                   help="seconds between progress tables (default: %(default)s)")
    add_launcher_flags(p)
    return p


def parse_settings(argv: Sequence[str] | None) -> SweepSettings:
    """Parse and check the sweep's flags; bad ones exit 2 with one line."""
    p = build_parser()
    a = p.parse_args(argv)
    # each run's torch threads are its Ray CPUs
    grid = grid_from_args(p, a, a.envs, "the sweep", a.cpus_per_run, SWEEP_OPTIONS)
    cuda = flag_value(grid.flags, "--device") == "cuda"
    if a.gpus_per_run > 0 and not cuda:
        p.error("--gpus-per-run > 0 needs --device cuda (the runs would not use the GPU)")
    if cuda and a.gpus_per_run == 0:
        p.error("'--device cuda' needs --gpus-per-run > 0 (Ray hides GPUs from tasks that reserve none)")
    return SweepSettings(grid, RayOptions(a.cpus_per_run, a.gpus_per_run, a.address, a.refresh),
                         a.out, a.target)


def run_sweep(s: SweepSettings, argv: Sequence[str]) -> int:
    """Run the sweep to the end; 0 if every run finished, 1 if any failed."""
    planned = plan_runs(s.grid, PROG)
    out = s.out.resolve()  # workers may run elsewhere: they get absolute paths
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    record = out / SWEEP_RECORD
    record.write_text(json.dumps({"argv": list(argv)}) + "\n")
    started = record.stat().st_mtime
    states = [RunState(run) for run in planned]
    for st in states:
        done = find_finished_run(runs_dir, st.run.config, st.run.trials)
        if done is not None:
            st.state, st.run_dir = "reused", done
    t0 = time.perf_counter()
    if any(st.state == "queued" for st in states):
        stopped = run_on_ray(states, runs_dir, started, t0, s.ray)
        if stopped is not None:
            return stopped
    print(format_table(states, time.perf_counter() - t0), flush=True)
    for env in s.grid.envs:  # each task's table and curves over its finished runs
        finished = [(st.run, st.run_dir) for st in states if st.run.env == env
                    and st.state in ("done", "reused") and st.run_dir is not None]
        if finished:
            print(f"{env}: {write_summary(out / env, finished, s.target)}")
    failed = [st for st in states if st.state == "failed"]
    for st in failed:
        where = f" (in {st.run_dir})" if st.run_dir is not None else ""
        print(f"failed: {st.run.label}: {st.error}{where}")
    print(f"runs: {runs_dir}")
    return 1 if failed else 0


def main(argv: Sequence[str] | None = None) -> int:
    given = list(sys.argv[1:] if argv is None else argv)
    return run_sweep(parse_settings(given), given)


if __name__ == "__main__":
    raise SystemExit(main())
