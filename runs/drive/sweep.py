"""``python -m runs.sweep``: every (task, model, bonus, seed) as one Ray task, on one machine or
a cluster.

Each run writes the run directory its launcher writes, under ``--out/runs``, found again by
its settings as ``runs.compare`` finds its own (:mod:`runs.drive.reuse`), so compare and the
results tools read the sweep's runs unchanged. The launchers' flags (``--population``, ``--horizon``, ...) go to
every run, as its own or after ``--``, but those it sets for each run itself
(:data:`runs.drive.plan.OWNED_FLAGS`), which it refuses after ``--``. Restarting a killed
sweep with the same command skips the finished runs and resumes the others from their
``checkpoint.pt``; a run that fails is reported and the others go on. At the end, each task
gets compare's table and learning curves of its finished runs in ``--out/<task>/``.
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from runs.argtypes import (
    CleanParser,
    csv_of,
    finite_float,
    nonnegative_float,
    nonnegative_int,
    one_of,
    positive_float,
    positive_int,
    require_writable,
)
from runs.drive import compare, summary
from runs.drive.plan import (
    OWNED_FLAGS,
    add_launcher_flags,
    flag_value,
    given_flags,
    model_label,
    preset_trials,
    refuse_owned_flags,
    repeated_value,
    run_argv,
)
from runs.drive.ray_runs import RayOptions, RunSpec, RunState, format_table, run_on_ray
from runs.drive.reuse import find_finished_run
from runs.launch import runner
from runs.launch.flags import add_flag, model_name
from runs.launch.models import MODELS
from runs.launch.owners import ENV_NAMES, launcher_for, launcher_key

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
    """A name of :data:`runs.launch.presets.PRESET_NAMES`."""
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
    eval_every: int = 0
    """Every this many trials an evaluation episode planned without the bonus (0: none)."""


def ray_gpus(text: str) -> float:
    """An argparse type: GPUs per Ray task. Ray takes fractions of one GPU or whole GPUs,
    nothing in between (1.5 is refused)."""
    value = nonnegative_float(text)
    if not math.isfinite(value) or (value > 1 and not value.is_integer()):
        raise argparse.ArgumentTypeError(f"{text} must be 0, a fraction in (0, 1] or a whole number")
    return value


def build_parser() -> CleanParser:
    """The sweep's flags."""
    p = CleanParser(prog="python -m runs.sweep", description="Run every (task, model, "
                        "bonus, seed) as one Ray task, on this machine or a Ray cluster; a "
                        "restart skips finished runs and resumes the others.")
    p.add_argument("--envs", type=csv_of(one_of(TASK_NAMES)), default=["cartpole"],
                   help=f"comma-separated, from: {', '.join(TASK_NAMES)}; custom is runs.custom's "
                   "env (then --env-id ID --reward M:F after --) (default: cartpole)")
    p.add_argument("--models", type=csv_of(model_name), default=["ensemble"],
                   help=f"comma-separated, from: {', '.join(MODELS)} (default: ensemble)")
    p.add_argument("--epistemic-bonus", type=csv_of(finite_float), default=["0"], metavar="BETAS",
                   help="comma-separated BETA values; every model runs with each (default: 0)")
    p.add_argument("--seeds", type=csv_of(nonnegative_int), default=["0", "1", "2"],
                   help="default: 0,1,2")
    add_flag(p, "--preset")
    add_flag(p, "--eval-every")
    p.add_argument("--trials", type=positive_int, default=None,
                   help="MPC trials per run (default: each task's preset)")
    p.add_argument("--cpus-per-run", type=positive_int, default=1, metavar="C",
                   help="CPUs Ray reserves per run; also its torch/OpenMP/XLA threads (default: 1)")
    p.add_argument("--gpus-per-run", type=ray_gpus, default=0.0, metavar="G",
                   help="GPUs Ray reserves per run, e.g. 0.25 puts four runs on a GPU (GPU memory "
                   "is not divided); needs --device cuda (default: 0)")
    p.add_argument("--address", default=None,
                   help="join a running Ray cluster: auto or HOST:PORT (default: start Ray here "
                   "with all of this machine's cores)")
    p.add_argument("--out", type=Path, default=Path("results/sweep"),
                   help="sweep directory; runs go in OUT/runs (default: %(default)s)")
    p.add_argument("--refresh", type=positive_float, default=5.0, metavar="S",
                   help="seconds between progress tables (default: %(default)s)")
    p.add_argument("extra", nargs="*", help="further launcher flags after --, passed to every run")
    p.set_defaults(launcher_flags=add_launcher_flags(p, OWNED_FLAGS))
    return p


def parse_settings(argv: Sequence[str] | None) -> SweepSettings:
    """Parse and check the sweep's flags; bad ones exit 2 with one line."""
    p = build_parser()
    a = p.parse_args(argv)
    for flag, values in (("--envs", a.envs), ("--models", a.models),
                         ("--epistemic-bonus", a.epistemic_bonus), ("--seeds", a.seeds)):
        dup = repeated_value(values)
        if dup is not None:
            p.error(f"{flag} lists '{dup}' twice")
    refuse_owned_flags(p, a.extra, "the sweep", SWEEP_OPTIONS)
    extra = [*given_flags(a, a.launcher_flags), *a.extra]
    cuda = flag_value(extra, "--device") == "cuda"
    if a.gpus_per_run > 0 and not cuda:
        p.error("--gpus-per-run > 0 needs --device cuda (the runs would not use the GPU)")
    if cuda and a.gpus_per_run == 0:
        p.error("'--device cuda' needs --gpus-per-run > 0 (Ray hides GPUs from tasks that reserve none)")
    require_writable(p, "--out", a.out, "dir")
    return SweepSettings(envs=tuple(a.envs), models=tuple(a.models), bonuses=tuple(a.epistemic_bonus),
                         seeds=tuple(a.seeds), preset=a.preset, trials=a.trials,
                         cpus_per_run=a.cpus_per_run, gpus_per_run=a.gpus_per_run,
                         address=a.address, out=a.out, extra=tuple(extra), refresh_s=a.refresh,
                         eval_every=a.eval_every)


def plan_runs(s: SweepSettings) -> list[RunSpec]:
    """Every run of the sweep with its resolved settings; a flag that no launcher accepts exits 2
    here, with the launcher's one-line error, before anything starts."""
    specs = []
    for env in s.envs:
        l = launcher_for(env)
        name = launcher_key(l)
        for model, bonus, seed in itertools.product(s.models, s.bonuses, s.seeds):
            trials = s.trials or preset_trials(l, env, model, s.preset, s.extra)
            # the runs' threads are Ray's CPUs, so compare's --threads C reuses them
            argv = run_argv(env, model, bonus, seed, trials, s.preset, s.extra, s.eval_every,
                            threads=s.cpus_per_run)
            settings = runner.resolved_settings(l, argv)
            specs.append(RunSpec(env, model, bonus, seed, name, tuple(argv), trials, settings))
    return specs


def write_summaries(s: SweepSettings, states: list[RunState], out: Path) -> dict[str, Path]:
    """Per task, compare's table and learning curves of the finished runs, in ``out/<task>/``
    (``summary.csv``, ``summary.md``, ``learning_curves.png``); rows by model, and by bonus
    when several are swept. Returns the ``summary.md`` written per task."""
    written = {}
    for env in s.envs:
        runs: dict[str, list[Path]] = {}
        trials: dict[str, int] = {}  # a reused run may have more
        for st in states:
            if st.spec.env == env and st.state in ("done", "reused") and st.run_dir is not None:
                label = model_label(st.spec.model, st.spec.bonus, s.bonuses)
                runs.setdefault(label, []).append(st.run_dir)
                trials[label] = st.spec.trials
        if not runs:
            continue
        where = out / env
        where.mkdir(parents=True, exist_ok=True)
        target = compare.TARGETS.get(env, float("inf"))
        summary.write_tables(where, [summary.summary_values(m, dirs, target, trials[m])
                                      for m, dirs in runs.items()])
        summary.plot_curves(where, runs, f"{env} ({s.preset} preset)", trials)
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
        done = find_finished_run(runs_dir, st.spec.settings, st.spec.trials)
        if done is not None:
            st.state, st.run_dir = "reused", done
    t0 = time.perf_counter()
    if any(st.state == "queued" for st in states):
        options = RayOptions(s.cpus_per_run, s.gpus_per_run, s.address, s.refresh_s)
        stopped = run_on_ray(states, runs_dir, started, t0, options)
        if stopped is not None:
            return stopped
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
