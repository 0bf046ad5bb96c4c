"""``python -m runs.compare``: run models over seeds and tabulate and plot their learning.

Writes ``summary.csv``, ``summary.md`` and ``learning_curves.png`` (mean and min-max band over
seeds per model) under ``--out``; each (model, seed) run lives in ``--out/runs`` and a finished
run with the same settings is reused, not rerun.
"""
from __future__ import annotations

import csv
import itertools
import json
import statistics
import sys
from pathlib import Path
from typing import Sequence

from runs import cli
from runs.launchers import LAUNCHERS
from runs.results import read_trials

TARGETS = {
    "cartpole": 170.0,  # the project's bar; the paper's figure is about 180
    "reacher3d": -40.0,  # published figures (tests/data/published_pets.json)
    "pusher": -67.0,
    "halfcheetah": 7000.0,
    "mountain_car": 1.0,  # every step costs -0.1 a^2 <= 0, so a return > 0 means the goal's +100
}
"""Return that counts as reached, per task, for the ``trials_to_*`` and ``wall_s_to_*`` columns."""


def _csv_list(text: str) -> list[str]:
    return [t for t in text.split(",") if t]


def find_finished_run(runs_dir: Path, argv: list[str], trials: int, settings: dict) -> Path | None:
    """A run in ``runs_dir`` launched with exactly ``argv`` whose trials all finished and whose
    ``config.json`` equals ``settings`` (a preset may have changed since)."""
    if not runs_dir.is_dir():
        return None
    for run in sorted(runs_dir.iterdir()):
        meta, trials_csv, config = run / "compare_argv.json", run / "trials.csv", run / "config.json"
        if not (meta.is_file() and trials_csv.is_file()) or json.loads(meta.read_text()) != argv:
            continue
        if not config.is_file() or json.loads(config.read_text()) != settings:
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


def main(argv: Sequence[str] | None = None) -> None:
    p = cli.CleanParser(prog="python -m runs.compare", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="cartpole", help="task name (default: %(default)s)")
    p.add_argument("--models", type=_csv_list, default=["ensemble"],
                   help=f"comma-separated, from: {', '.join(cli.MODELS)} (default: ensemble)")
    p.add_argument("--seeds", type=_csv_list, default=["0", "1", "2"], help="default: 0,1,2")
    p.add_argument("--epistemic-bonus", type=_csv_list, default=["0"],
                   help="comma-separated BETA values; each model runs with each (default: 0)")
    p.add_argument("--eval-every", type=int, default=0,
                   help="passed to the runs: evaluation episodes without the bonus every N trials")
    p.add_argument("--preset", default="fast", choices=("fast", "paper"))
    p.add_argument("--trials", type=int, default=15)
    p.add_argument("--target", type=float, default=None,
                   help="return counted as reached (default: per task, cartpole 170)")
    p.add_argument("--out", type=Path, default=None, help="default: results/compare-<env>")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads per run")
    p.add_argument("extra", nargs="*", help="further launcher flags after --, passed to every run")
    args = p.parse_args(argv)
    launcher = next((l for l in LAUNCHERS.values() if args.env in l.envs), None)
    if launcher is None:
        known = sorted(e for l in LAUNCHERS.values() for e in l.envs)
        p.error(f"--env '{args.env}' is not one of {', '.join(known)}")
    for m in args.models:
        if m not in cli.MODELS:
            p.error(f"model '{m}' is not one of {', '.join(cli.MODELS)}")
    for s in args.seeds:
        if not s.isdigit():
            p.error(f"seed '{s}' is not a non-negative integer")
    for b in args.epistemic_bonus:
        try:
            float(b)
        except ValueError:
            p.error(f"--epistemic-bonus value '{b}' is not a number")
    target = args.target if args.target is not None else TARGETS.get(args.env, float("inf"))
    out = args.out or Path("results") / f"compare-{args.env}"
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    runs: dict[str, list[Path]] = {}
    plain = args.epistemic_bonus == ["0"]
    for model, bonus, seed in itertools.product(args.models, args.epistemic_bonus, args.seeds):
        label = model if plain else f"{model} β={bonus}"
        run_argv = ["--env", args.env, "--model", model, "--seed", seed, "--preset",
                    args.preset, "--trials", str(args.trials), *args.extra]
        if float(bonus):
            run_argv += ["--epistemic-bonus", bonus]
        if args.eval_every:
            run_argv += ["--eval-every", str(args.eval_every)]
        if args.threads:
            run_argv += ["--threads", str(args.threads)]
        settings = cli.resolved_settings(launcher.prog, launcher.envs, launcher.default_env, run_argv)
        done = find_finished_run(runs_dir, run_argv, args.trials, settings)
        if done is None:
            print(f"running {label} seed {seed}", file=sys.stderr)
            tag = lambda d, a=run_argv: (d / "compare_argv.json").write_text(json.dumps(a))  # noqa: E731
            done = cli.main(launcher.prog, launcher.envs, launcher.default_env,
                            [*run_argv, "--out", str(runs_dir), "--no-progress"], on_start=tag)
        else:
            print(f"reusing {done}", file=sys.stderr)
        runs.setdefault(label, []).append(done)
    rows = [summarise(m, dirs, target) for m, dirs in runs.items()]
    write_tables(out, rows)
    plot_curves(out, runs, f"{args.env} ({args.preset} preset)")
    print((out / "summary.md").read_text())
    print(f"results: {out}")


if __name__ == "__main__":
    main()
