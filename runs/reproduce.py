"""``python -m runs.reproduce --task cartpole --model ensemble``: run a task (the paper preset
on a GPU, the fast one on a CPU, by default) and print its best return within the published
trials beside the published PETS figure (runs/data)."""
from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from runs.argtypes import CleanParser, require_writable
from runs.drive.plan import run_argv
from runs.launch import runner
from runs.launch.flags import add_flag
from runs.launch.owners import launcher_for
from runs.launch.settings import resolve
from runs.rundir.config import upgrade_config
from runs.rundir.json_files import read_json
from runs.rundir.names import CONFIG, TRIALS
from runs.rundir.published import published_figures
from runs.rundir.trials import read_trials


def best_return(run_dir: Path, trials: int | None = None) -> float:
    """Best MPC return of a run (trials 1..``trials``)."""
    rows = [r for r in read_trials(run_dir / TRIALS)[1:]
            if trials is None or int(r["trial"]) <= trials]
    return max(float(r["return"]) for r in rows)


def build_parser(figures: dict[str, dict]) -> CleanParser:
    """The reproduction's flags, typed as the launchers type them."""
    p = CleanParser(prog="python -m runs.reproduce", description=__doc__.split("\n\n")[0])
    p.add_argument("--task", required=True, choices=tuple(figures))
    add_flag(p, "--model")
    add_flag(p, "--preset", default=None,
             help="fast or paper (default: paper with --device cuda; fast on a CPU, where the "
                  "paper's hyperparameters take many seconds per action)")
    add_flag(p, "--trials", help="MPC trials (default: the published figure's)")
    add_flag(p, "--seed")
    add_flag(p, "--device")
    add_flag(p, "--out", default=Path("results") / "reproduce")
    add_flag(p, "--threads")
    add_flag(p, "--resume", help="continue a killed reproduction from its last finished trial")
    return p


def main(argv: Sequence[str] | None = None) -> None:
    figures = published_figures()
    p = build_parser(figures)
    args = p.parse_args(argv)
    fig = figures[args.task]
    if args.resume is not None:
        launch = ["--resume", str(args.resume)]
    else:
        require_writable(p, "--out", args.out, "dir")  # a resume writes in its run directory
        preset = args.preset or ("paper" if args.device == "cuda" else "fast")
        if args.preset is None and preset == "fast":
            print("note: the fast preset, on a CPU; --preset paper runs the paper's "
                  "hyperparameters (GPU-sized)", file=sys.stderr)
        launch = run_argv(args.task, args.model, "0", str(args.seed), args.trials or fig["trials"],
                          preset, ["--device", args.device, "--out", str(args.out)],
                          threads=args.threads)
    run_dir = runner.run(resolve(launcher_for(args.task), launch))
    print(report(run_dir, fig))


def report(run_dir: Path, fig: dict) -> str:
    """One line: the run's best return and trials beside the published figure."""
    config = upgrade_config(read_json(run_dir / CONFIG))
    rows = read_trials(run_dir / TRIALS)
    best = best_return(run_dir, fig["trials"])
    ok = best >= fig["return"] - fig["tolerance"]
    return (f"{config['task']} {config['model']} {config['preset']}: best return {best:.1f} in "
            f"{min(len(rows) - 1, fig['trials'])} trials; published about {fig['return']:g} within {fig['trials']} "
            f"trials (tolerance {fig['tolerance']:g}): {'reached' if ok else 'not reached'}")


if __name__ == "__main__":
    main()
