"""Score a run's fitted model as a predictive distribution on transitions it never saw.

For each run and each ``--trials`` entry T, the model that planned trial T (the run's fits
replayed up to T, as ``runs.evaluate --trial`` does) is scored on the transitions of trials
T .. T + ``--heldout`` - 1 of the run itself, or of ``--data OTHER_RUN`` (a run of the same task):
MSE, marginal NLL, joint NLL at tau over random, dyadic and consecutive-step sets, the
epistemic and aleatoric variance, and the calibration of the epistemic variance against the
mean's squared error (pets_torch/model_scores.py). Both models go through one code path.

With ``--final`` the run's checkpoint model (the one its next trial would have planned with:
no fits replayed) is scored too, on ``--data``'s trials from ``--from A`` on: transitions of
another run, which that model never saw. ``--from`` moves every model's held-out trials.

``python -m runs.quality RUN_DIR [RUN_DIR ...] --trials 10,20 [--data OTHER_RUN] [--out DIR]``
``python -m runs.quality RUN_DIR --final --data OTHER_RUN --from 91 --heldout 10``
``python -m runs.quality RUN_DIR --trials 91 --set min_logvar_gap=2`` (the fits replayed with a
model setting changed)
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from pets_torch.buffer import ReplayBuffer, model_data
from pets_torch.model_scores import Scores, score
from runs.argtypes import (
    ToolParser,
    command,
    positive_int,
    positive_ints,
    write_out,
)
from runs.inspect.run_model import add_model_flags, load_run_model, use_run_threads
from runs.rundir.checkpoint import load_checkpoint
from runs.rundir.config import read_config
from runs.rundir.errors import RunFileError
from runs.rundir.names import CHECKPOINT, CONFIG, TRIALS
from runs.rundir.png import save_figure
from runs.rundir.trials import read_trials


@dataclass(frozen=True)
class ModelScore:
    """One (run, trial) model's scores on one set of held-out transitions."""

    run: str
    """The run directory's name."""
    model: str
    """``ensemble`` or ``epinet`` (with its prior scale)."""
    trial: int
    """The trial whose planning model is scored (with ``--final``, the trial after the run's
    last: the checkpoint's model plans it)."""
    heldout: str
    """Where the held-out transitions come from: ``RUN trials A-B``."""
    transitions: int
    """Held-out transitions scored."""
    scores: Scores


def heldout_transitions(data_dir: Path, first: int, count: int, device: str
                        ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, list[int], str]:
    """``(obs, act, next_obs, episode_lengths, label)`` of trials ``first`` .. ``first + count
    - 1`` of ``data_dir`` (fewer where the run ends sooner); ValueError past its end."""
    steps = [int(r["env_steps"]) for r in read_trials(data_dir / TRIALS)]
    last = min(first + count, len(steps)) - 1
    if first >= len(steps):
        raise ValueError(f"{data_dir} has trials 0-{len(steps) - 1}: nothing held out from "
                         f"trial {first} on")
    checkpoint = load_checkpoint(data_dir / CHECKPOINT, map_location=device)
    obs, act, nxt = ReplayBuffer.from_state(checkpoint["buffer"]).tensors(device=device)
    lo, hi = steps[first - 1], steps[last]
    lengths = [steps[t] - steps[t - 1] for t in range(first, last + 1)]
    return obs[lo:hi], act[lo:hi], nxt[lo:hi], lengths, f"{data_dir.name} trials {first}-{last}"


def score_runs(run_dirs: Sequence[Path], trials: Sequence[int], heldout: int,
               data_dir: Path | None = None, tau: int = 10, num_indices: int = 32,
               seed: int = 0, final: bool = False, first: int | None = None,
               changes: str = "") -> list[ModelScore]:
    """Every (run, trial) model of ``run_dirs`` scored on held-out transitions (see the module
    docstring), then with ``final`` each run's checkpoint model; the held-out trials start at
    ``first`` (default: the model's trial). ``seed`` drives the index samples and the random
    and dyadic sets; ``changes`` (``key=value,...``) replays the fits with those model
    settings changed (:func:`runs.inspect.run_model.load_run_model`). ValueError for a
    ``final`` without a ``data_dir`` and ``first``, or with ``changes``."""
    if final and changes:
        raise ValueError(f"--set '{changes}' changes the model whose fits are replayed; --final "
                         "scores the checkpoint's model, which has none")
    if final and (data_dir is None or first is None):
        raise ValueError("--final scores the checkpoint's model, which was fitted on every trial "
                         "of its run: give --data OTHER_RUN and --from A (its first held-out "
                         "trial)")
    results = []
    for run_dir in run_dirs:
        config = read_config(run_dir / CONFIG)
        if data_dir is not None:
            theirs = read_config(data_dir / CONFIG)
            if theirs["task"] != config["task"]:
                raise ValueError(f"--data {data_dir}: a run of {theirs['task']}, not of "
                                 f"{config['task']} as {run_dir} is")
        # the checkpoint's model plans the trial after the last one in trials.csv
        models = [*trials, *([len(read_trials(run_dir / TRIALS))] if final else [])]
        for i, trial in enumerate(models):
            is_final = i >= len(trials)
            settings, model = load_run_model(run_dir, trial=None if is_final else trial,
                                             changes=changes)
            source = data_dir or run_dir
            device = str(config.get("device", "cpu"))
            obs, act, nxt, lengths, label = heldout_transitions(
                source, trial if first is None else first, heldout, device)
            inputs, targets = model_data(settings.task, obs, act, nxt)
            gen = torch.Generator(device=device).manual_seed(seed)
            scores = score(model, inputs, targets, gen, tau=tau, num_indices=num_indices,
                           episode_lengths=lengths)
            name = settings.model
            if name in ("epinet", "epinets"):
                name += f" (prior {settings.model_config.prior_scale:g})"
            if changes:
                name += f" with {changes}"
            results.append(ModelScore(run_dir.name, name, trial, label, inputs.shape[0], scores))
    return results


TABLE_KEY = (
    "Key: NLLs in nats per transition, lower is better. *MSE*: squared error of the "
    "index-mean prediction, per output. *NLL*: marginal NLL, -log of the mean over indices of "
    "p(y | x, index). *NLL, means centred*: the same with every index's mean moved onto the "
    "index-mean (NLL minus it is what the spread of the means adds). "
    "*joint random* / *joint dyadic* / *joint consecutive*: joint NLL of tau transitions drawn "
    "at random, from two anchors' neighbourhoods, or consecutive in one trajectory (Osband et "
    "al.'s joint log-loss; lower than the marginal NLL where the model knows that its errors "
    "are shared). *epistemic var* / *aleatoric var*: mean variance of the index means, mean "
    "predicted variance. *rank corr*: Spearman correlation over inputs of the epistemic "
    "variance with the index-mean's squared error (1: the spread ranks inputs as the errors "
    "do).")
"""What :func:`format_table`'s columns mean, written under it."""


def format_table(results: Sequence[ModelScore]) -> str:
    """A markdown table, one row per scored model (NLLs in nats per transition), and its key
    (:data:`TABLE_KEY`)."""
    lines = ["| run | model | trial | held out | MSE | NLL | NLL, means centred | joint random | "
             "joint dyadic | joint consecutive | epistemic var | aleatoric var | rank corr |",
             "| --- | --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: "
             "| ---: |"]
    for r in results:
        s = r.scores
        consecutive = "" if s.joint_consecutive is None else f"{s.joint_consecutive:.2f}"
        lines.append(f"| {r.run} | {r.model} | {r.trial} | {r.heldout} | {s.mse:.3g} | "
                     f"{s.marginal_nll:.2f} | {s.centred_nll:.2f} | {s.joint_random:.2f} | "
                     f"{s.joint_dyadic:.2f} | "
                     f"{consecutive} | {s.epistemic_var:.3g} | {s.aleatoric_var:.3g} | "
                     f"{s.calibration.rank_correlation:.2f} |")
    return "\n".join([*lines, "", TABLE_KEY])


def plot_calibration(results: Sequence[ModelScore], path: Path) -> Path:
    """``path``: per scored model, the mean squared error of the index-mean against the mean
    predicted epistemic variance, by bins of the latter (log-log; the diagonal is calibrated)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5))
    lows, highs = [], []
    for r in results:
        cal = r.scores.calibration
        ax.plot(cal.predicted, cal.observed, "o-", label=f"{r.model}, {r.run}, trial {r.trial}")
        lows.append(min(*cal.predicted, *cal.observed))
        highs.append(max(*cal.predicted, *cal.observed))
    lo, hi = max(min(lows), 1e-12), max(highs)
    ax.plot([lo, hi], [lo, hi], "k:", label="calibrated")
    ax.set_xscale("log")
    ax.set_yscale("log")
    return save_figure(fig, ax, path, "predicted epistemic variance (bin mean)",
                       "squared error of the index-mean (bin mean)", "", legend_size=7)


def build_parser() -> ToolParser:
    p = ToolParser(prog="python -m runs.quality", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dirs", type=Path, nargs="+", metavar="RUN_DIR", help="run directories")
    p.add_argument("--trials", type=positive_ints, default=(), metavar="T,T,...",
                   help="score the model that planned each of these trials")
    p.add_argument("--final", action="store_true",
                   help="also score the checkpoint's model (no fits replayed); needs --data "
                   "and --from")
    p.add_argument("--heldout", type=positive_int, default=5, metavar="K",
                   help="held-out trials from trial T on (default: %(default)s)")
    p.add_argument("--from", dest="first", type=positive_int, default=None, metavar="A",
                   help="held-out trials from trial A on instead, for every model")
    p.add_argument("--data", type=Path, default=None, metavar="OTHER_RUN",
                   help="take the held-out transitions from this run of the same task")
    p.add_argument("--set", dest="changes", default="", metavar="KEY=VALUE,...",
                   help="replay the fits with these numeric model settings changed (a what-if, "
                   "e.g. min_logvar_gap=2 or prior_scale=3); not with --final")
    p.add_argument("--tau", type=positive_int, default=10, help="transitions per joint set "
                   "(default: %(default)s)")
    p.add_argument("--indices", type=positive_int, default=32,
                   help="index samples of an epinet (an ensemble uses its members; default: "
                   "%(default)s)")
    p.add_argument("--seed", type=int, default=0, help="index samples and random sets")
    add_model_flags(p, dtype=False)
    p.add_out("--out", kind="dir", default=None,
              help="write quality.md, quality.json and calibration.png into this directory")
    return p


def main(argv: Sequence[str] | None = None) -> list[ModelScore]:
    p = build_parser()
    args = p.parse_args(argv)
    use_run_threads(args.threads, args.run_dirs[0])
    try:
        trials = list(args.trials)
        if not trials and not args.final:
            raise ValueError("nothing to score: give --trials T,T,... or --final")
        for run_dir in [*args.run_dirs, *([args.data] if args.data else [])]:
            if not (run_dir / CHECKPOINT).is_file():
                raise ValueError(f"{run_dir}: no {CHECKPOINT} (not a run directory?)")
        results = score_runs(args.run_dirs, trials, args.heldout, args.data, args.tau,
                             args.indices, args.seed, args.final, args.first, args.changes)
    except (ValueError, RunFileError) as err:
        p.error(str(err))
    table = format_table(results)
    print(table)
    if args.out is not None:
        write_out(p.prog, args.out, lambda: _write(args.out, table, results))
    return results


def _write(out: Path, table: str, results: list[ModelScore]) -> None:
    """``--out``'s directory: the table, the JSON and the calibration plot."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "quality.md").write_text(table + "\n")
    (out / "quality.json").write_text(json.dumps([asdict(r) for r in results], indent=1) + "\n")
    plot_calibration(results, out / "calibration.png")


console = command(main)
"""The console script ``pets-quality``: :func:`main`, its return value kept from the exit status."""


if __name__ == "__main__":
    console()
