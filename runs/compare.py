"""``python -m runs.compare``: run models over seeds and tabulate and plot their learning.

Writes ``summary.csv``, ``summary.md`` and ``learning_curves.png`` (mean and min-max band over
seeds per model) under ``--out``; each (model, seed) run lives in ``--out/runs`` and a finished
run with the same settings is reused, not rerun.
"""
from __future__ import annotations

import argparse
import csv
import itertools
import json
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from pets_torch.tasks import TASKS
from runs import cli
from runs.flags import CleanParser, add_flag, csv_of, finite_float, model_name, nonnegative_int
from runs.launchers import launcher_for
from runs.models import MODELS
from runs.results import read_trials
from runs.run_files import RunFileError, read_argv, read_json
from runs.settings import RunSettings, fail, resolve

TARGETS: dict[str, float] = {name: entry.target_return for name, entry in TASKS.items()
                             if entry.target_return is not None}
"""Return that counts as reached, per task, for the ``trials_to_*`` and ``wall_s_to_*`` columns
(:attr:`pets_torch.tasks.TaskEntry.target_return`)."""
TAG = "compare_argv.json"
"""A run's command line as compare built it, in its directory; what reuse matches on."""


@dataclass(frozen=True)
class PlannedRun:
    """One (model, bonus, seed) run of a comparison, resolved before any run starts."""

    label: str
    """The model's row in the table (with the bonus when several are compared)."""
    argv: tuple[str, ...]
    """The launcher flags, as written to ``compare_argv.json`` (without ``--out``)."""
    trials: int
    """MPC trials; a finished run has ``trials + 1`` rows."""
    settings: RunSettings
    """The resolved settings, ``--out`` and ``--no-progress`` included."""

    @property
    def config(self) -> dict[str, Any]:
        """The ``config.json`` a reusable run must have."""
        return self.settings.config()


def canonical_argv(argv: Sequence[str]) -> tuple[tuple[str, ...], ...]:
    """``argv`` as its flags with their values, sorted by flag: two command lines that differ
    only in the order of their flags (``--seed 1 --trials 5`` and ``--trials 5 --seed 1``, or
    ``--trials=5``) launch the same run. A repeated flag keeps its order (the last one wins)."""
    items: list[list[str]] = []
    for tok in argv:
        if tok.startswith("--"):
            items.append(tok.split("=", 1))
        elif items:
            items[-1].append(tok)
        else:  # a positional value before any flag
            items.append([tok])
    return tuple(sorted((tuple(i) for i in items), key=lambda item: item[0]))


def find_finished_run(runs_dir: Path, argv: Sequence[str], trials: int, settings: dict) -> Path | None:
    """A run in ``runs_dir`` launched with ``argv`` (flags in any order) whose trials all
    finished and whose ``config.json`` equals ``settings`` (a preset may have changed since)."""
    if not runs_dir.is_dir():
        return None
    wanted = canonical_argv(argv)
    for run in sorted(runs_dir.iterdir()):
        meta, trials_csv, config = run / TAG, run / "trials.csv", run / "config.json"
        if not (meta.is_file() and trials_csv.is_file()):
            continue
        try:  # read as data; a tag or config that is not what compare writes is not a match
            if canonical_argv(read_argv(meta)) != wanted or read_json(config) != settings:
                continue
        except RunFileError:
            continue
        if len(read_trials(trials_csv)) >= trials + 1:
            return run
    return None


def _mean_std(values: list[float]) -> str:
    if not values:
        return "n/a"
    if len(values) == 1:
        return f"{values[0]:.1f}"
    return f"{statistics.mean(values):.1f} ± {statistics.stdev(values):.1f}"


def summarise(model: str, runs: list[Path], target: float) -> dict[str, str]:
    """One table row: best/final return, trials and wall time to target, costs."""
    best, final, reach, reach_s, wall, train, plan = [], [], [], [], [], [], []
    best_eval, eval_reach = [], []
    for run in runs:
        rows = read_trials(run / "trials.csv")
        mpc = rows[1:]
        rets = [float(r["return"]) for r in mpc]
        best.append(max(rets))
        final.append(rets[-1])
        evals = [(int(r["trial"]), float(r["eval_return"])) for r in mpc if r.get("eval_return")]
        if evals:
            best_eval.append(max(e for _, e in evals))
            hit_eval = next((t for t, e in evals if e >= target), None)
            if hit_eval is not None:
                eval_reach.append(float(hit_eval))
        hit = next((r for r in mpc if float(r["return"]) >= target), None)
        if hit is not None:
            reach.append(float(hit["trial"]))
            reach_s.append(float(hit["wall_s"]))
        wall.append(float(rows[-1]["wall_s"]))
        train.append(sum(float(r["train_s"]) for r in mpc))
        plan.append(statistics.mean(float(r["plan_ms_per_step"]) for r in mpc))
    return {
        "model": model, "seeds": str(len(runs)),
        "best_return": _mean_std(best), "final_return": _mean_std(final),
        f"trials_to_{target:g}": _mean_std(reach) + f" ({len(reach)}/{len(runs)} reached)",
        f"wall_s_to_{target:g}": _mean_std(reach_s),
        "wall_s": _mean_std(wall), "train_s": _mean_std(train),
        "plan_ms_per_step": _mean_std(plan),
        # evaluation episodes (``--eval-every``): planned without the epistemic bonus
        "best_eval_return": _mean_std(best_eval),
        f"eval_trials_to_{target:g}": _mean_std(eval_reach)
        + (f" ({len(eval_reach)}/{len(runs)} reached)" if best_eval else ""),
    }


def write_tables(out: Path, rows: list[dict[str, str]]) -> None:
    """``summary.csv`` and ``summary.md``."""
    cols = list(rows[0])
    with (out / "summary.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, cols)
        w.writeheader()
        w.writerows(rows)
    lines = ["| " + " | ".join(cols) + " |", "|" + " --- |" * len(cols)]
    lines += ["| " + " | ".join(r[c] for c in cols) + " |" for r in rows]
    (out / "summary.md").write_text("\n".join(lines) + "\n")


def plot_curves(out: Path, runs: dict[str, list[Path]], title: str) -> Path:
    """``learning_curves.png``: mean return per trial with the min-max band over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, dirs in runs.items():
        curves = [[float(r["return"]) for r in read_trials(d / "trials.csv")] for d in dirs]
        n = min(len(c) for c in curves)
        arr = np.array([c[:n] for c in curves])
        x = np.arange(n)
        line, = ax.plot(x, arr.mean(0), label=f"{label} (mean of {len(dirs)})")
        ax.fill_between(x, arr.min(0), arr.max(0), alpha=0.2)
        evals = [{int(r["trial"]): float(r["eval_return"]) for r in read_trials(d / "trials.csv")
                  if r.get("eval_return")} for d in dirs]
        shared = sorted(set.intersection(*(set(e) for e in evals)))
        if shared:  # evaluation episodes, planned without the bonus
            ax.plot(shared, [statistics.mean(e[t] for e in evals) for t in shared], "o--",
                    color=line.get_color(), label=f"{label}, evaluation (no bonus)")
    ax.set_xlabel("trial (0 = random actions)")
    ax.set_ylabel("return")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = out / "learning_curves.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def build_parser() -> CleanParser:
    """The comparison's flags; those it passes to the runs are typed as the launchers type them."""
    p = CleanParser(prog="python -m runs.compare", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="cartpole", choices=tuple(TASKS),
                   help="task name (default: %(default)s)")
    p.add_argument("--models", type=csv_of(model_name), default=["ensemble"],
                   help=f"comma-separated, from: {', '.join(MODELS)} (default: ensemble)")
    p.add_argument("--seeds", type=csv_of(nonnegative_int), default=["0", "1", "2"],
                   help="comma-separated (default: 0,1,2)")
    p.add_argument("--epistemic-bonus", type=csv_of(finite_float), default=["0"],
                   help="comma-separated BETA values; each model runs with each (default: 0)")
    add_flag(p, "--eval-every")
    add_flag(p, "--preset")
    add_flag(p, "--trials", default=15, help="MPC trials per run (default: %(default)s)")
    p.add_argument("--target", type=finite_float, default=None,
                   help="return counted as reached (default: per task, cartpole 170)")
    p.add_argument("--out", type=Path, default=None, help="default: results/compare-<env>")
    add_flag(p, "--threads", help="torch CPU threads per run (default: each model's)")
    p.add_argument("extra", nargs="*", help="further launcher flags after --, passed to every run")
    return p


def run_argv(args: argparse.Namespace, model: str, bonus: str, seed: str) -> list[str]:
    """One run's launcher flags (the sweep builds the same, so each reuses the other's runs)."""
    argv = ["--env", args.env, "--model", model, "--seed", seed, "--preset", args.preset,
            "--trials", str(args.trials), *args.extra]
    if float(bonus):
        argv += ["--epistemic-bonus", bonus]
    if args.eval_every:
        argv += ["--eval-every", str(args.eval_every)]
    if args.threads:
        argv += ["--threads", str(args.threads)]
    return argv


def plan_runs(args: argparse.Namespace, runs_dir: Path) -> list[PlannedRun]:
    """Every (model, bonus, seed) run, each resolved and checked: a setting that cannot run
    exits 2 here with the launcher's one-line error, before any run starts."""
    launcher = launcher_for(args.env)
    plain = args.epistemic_bonus == ["0"]
    planned = []
    for model, bonus, seed in itertools.product(args.models, args.epistemic_bonus, args.seeds):
        argv = run_argv(args, model, bonus, seed)
        settings = resolve(launcher, [*argv, "--out", str(runs_dir), "--no-progress"])
        label = model if plain else f"{model} β={bonus}"
        planned.append(PlannedRun(label, tuple(argv), args.trials, settings))
    return planned


def run_or_reuse(run: PlannedRun, runs_dir: Path) -> Path:
    """The directory of a finished run made with the same flags and settings, else a new run's."""
    done = find_finished_run(runs_dir, list(run.argv), run.trials, run.config)
    if done is not None:
        print(f"reusing {done}", file=sys.stderr)
        return done
    print(f"running {run.label} seed {run.settings.seed}", file=sys.stderr)
    tag = lambda d: (d / TAG).write_text(json.dumps(list(run.argv)))  # noqa: E731
    return cli.run(run.settings, on_start=tag)


def main(argv: Sequence[str] | None = None) -> None:
    p = build_parser()
    args = p.parse_args(argv)
    out = args.out or Path("results") / f"compare-{args.env}"
    runs_dir = out / "runs"
    planned = plan_runs(args, runs_dir)
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        fail(p.prog, f"--out {out}: cannot write there ({err.strerror or err})")
    runs: dict[str, list[Path]] = {}
    for run in planned:
        runs.setdefault(run.label, []).append(run_or_reuse(run, runs_dir))
    target = args.target if args.target is not None else TARGETS.get(args.env, float("inf"))
    write_tables(out, [summarise(m, dirs, target) for m, dirs in runs.items()])
    plot_curves(out, runs, f"{args.env} ({args.preset} preset)")
    print((out / "summary.md").read_text())
    print(f"results: {out}")


if __name__ == "__main__":
    main()
