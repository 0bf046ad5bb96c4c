"""``python -m runs.compare``: run models over seeds and tabulate and plot their learning.

Writes ``summary.csv`` (mean, std, min, max and n over seeds per column), ``summary.md`` (mean
and min-max) and ``learning_curves.png`` (mean and min-max band over seeds per model) under
``--out``, by default ``results/compare-<env>-<hash of the resolved settings>``. Each (model,
bonus, seed) run lives in ``--out/runs``: a finished run with the same settings is reused, an
interrupted one resumed from its checkpoint. The launchers' flags (``--population``,
``--horizon``, ...) go to every run, but those it sets for each run itself
(:data:`runs.drive.plan.OWNED_FLAGS`), which it refuses after ``--``.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from pets_torch.loop import TrialResult
from runs.argtypes import CleanParser, fail
from runs.drive.plan import (
    PlannedRun,
    add_grid_options,
    add_launcher_flags,
    grid_from_args,
    plan_runs,
    where_free,
    write_summary,
)
from runs.drive.reuse import run_or_reuse
from runs.launch.flags import add_flag
from runs.launch.owners import ENV_NAMES

COMPARE_RECORD = "compare.json"
"""``--out/compare.json``: the comparison's own command line, rewritten at every start."""


def build_parser() -> CleanParser:
    """The comparison's flags; those it passes to the runs are typed as the launchers type them."""
    p = CleanParser(prog="python -m runs.compare", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="cartpole", choices=ENV_NAMES,
                   help="task name, or custom (then --env-id ID --reward M:F after --; "
                   "default: %(default)s)")
    add_grid_options(p)
    p.add_argument("--out", type=Path, default=None,
                   help="where the tables, the plot and runs/ go (default: results/compare-ENV-"
                   "HASH, HASH from every run's resolved settings: another comparison gets "
                   "another directory, the same one finds its runs again)")
    add_flag(p, "--threads", help="torch CPU threads per run (default: each model's)")
    add_launcher_flags(p)
    return p


def plan(p: argparse.ArgumentParser, args: argparse.Namespace) -> list[PlannedRun]:
    """Every (model, bonus, seed) run of the parsed ``args``, each resolved and checked
    (:func:`runs.drive.plan.plan_runs`); a flag or setting that cannot run exits 2 here."""
    return plan_runs(grid_from_args(p, args, [args.env], "the comparison", args.threads), p.prog)


def default_out(env: str, planned: Sequence[PlannedRun]) -> Path:
    """``results/compare-<env>-<hash>``: the hash of every planned run's label and resolved
    settings but where it runs (:data:`runs.rundir.IGNORED_SETTINGS`), so a comparison of other
    settings gets a directory of its own and the same comparison finds its runs again."""
    settings = [[run.row, where_free(run.config)] for run in planned]
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:8]
    return Path("results") / f"compare-{env}-{digest}"


def trial_line(run: PlannedRun) -> Callable[[TrialResult], None]:
    """A line on stderr per finished trial of ``run``: the runs themselves show no progress bar."""
    def show(r: TrialResult) -> None:
        print(f"{run.row} seed {run.settings.seed}: trial {r.trial}/{run.trials} return "
              f"{r.ret:.1f}", file=sys.stderr, flush=True)

    return show


def main(argv: Sequence[str] | None = None) -> None:
    given = list(sys.argv[1:] if argv is None else argv)
    p = build_parser()
    args = p.parse_args(given)
    planned = plan(p, args)
    out = args.out if args.out is not None else default_out(args.env, planned)
    runs_dir = out / "runs"
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
        (out / COMPARE_RECORD).write_text(json.dumps({"argv": given}) + "\n")
    except OSError as err:
        fail(p.prog, f"--out {out}: cannot write there ({err.strerror or err})")
    print(f"comparison in {out}", file=sys.stderr)
    finished = [(run, run_or_reuse(run, runs_dir, f"{run.row} seed {run.settings.seed}",
                                   trial_line(run))) for run in planned]
    print(write_summary(out, finished, args.target).read_text())
    print(f"results: {out}")


if __name__ == "__main__":
    main()
