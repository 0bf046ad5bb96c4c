"""``python -m tools.prior_fit``: how the epinet's prior scale changes what one fit learns, on a
recorded run's own data.

Fits the ensemble and the epinet at several prior scales on the first ``TRAIN`` transitions of
a run's replay buffer (trial 0 on), as a run's trial would (fast preset, its step cap), and
scores each on the next ``HELD`` transitions, which no fit saw: held-out predictive NLL
(nats), mean aleatoric variance, mean epistemic JSD and the MSE of the index-mean prediction.
Either model is fit whatever model the run planned with, so an ensemble run's data can judge an
epinet's prior (``runs.quality --set prior_scale=S`` instead replays the run's own model).

``python -m tools.prior_fit RUN_DIR TRAIN HELD [SCALES [STEPS]]``, e.g.
``python -m tools.prior_fit results/repro/halfcheetah-ensemble-tsinf-fast-s0 6000 2000
1,0.3,0.1``. ``STEPS`` (e.g. ``2500,10000``) fits both models at each cap on gradient steps
instead of the preset's. One torch thread, XLA on one thread.
"""
from __future__ import annotations

import argparse
import functools
import json
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import torch

from pets_torch.buffer import ReplayBuffer, model_data
from pets_torch.loop import Streams
from pets_torch.tasks import make_task
from pets_torch.uncertainty import measure
from runs.launch.models import keep_xla_to_one_thread
from runs.launch.presets import Preset, get_preset, make_model
from runs.rundir import CHECKPOINT, CONFIG, load_checkpoint


def variants(preset: Preset, scales: Sequence[float],
             caps: Sequence[int | None]) -> list[tuple[str, str, Preset]]:
    """``(label, model name, preset)`` per row: per cap (``None``: the preset's), the ensemble
    then the epinet at each prior scale."""
    rows = []
    for cap in caps:
        p = preset if cap is None else preset.map_models(
            functools.partial(replace, max_train_steps=cap))
        steps = "" if cap is None else f", {cap} steps"
        rows.append((f"ensemble{steps}", "ensemble", p))
        rows += [(f"epinet prior {s:g}{steps}", "epinet",
                  replace(p, epinet=replace(p.epinet, prior_scale=s))) for s in scales]
    return rows


def main(argv: Sequence[str] | None = None) -> None:
    """Fit every variant once and print one row each."""
    p = argparse.ArgumentParser(prog="python -m tools.prior_fit",
                                description="one fit per epinet prior scale on a run's data")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run directory (any model)")
    p.add_argument("train", type=int, metavar="TRAIN", help="transitions fit on, from the first")
    p.add_argument("held", type=int, metavar="HELD", help="the next transitions, scored")
    p.add_argument("scales", nargs="?", default="1,0.3,0.1", metavar="SCALES",
                   help="prior scales, comma-separated (default: %(default)s)")
    p.add_argument("steps", nargs="?", default=None, metavar="STEPS",
                   help="caps on gradient steps, comma-separated (default: the preset's)")
    args = p.parse_args(argv)
    keep_xla_to_one_thread()  # before jax is imported: XLA on one core, as a run beside another
    torch.set_num_threads(1)
    scales = [float(s) for s in args.scales.split(",")]
    caps: list[int | None] = [int(c) for c in args.steps.split(",")] if args.steps else [None]
    task_name = json.loads((args.run_dir / CONFIG).read_text())["task"]
    task = make_task(task_name)
    buffer = ReplayBuffer.from_state(load_checkpoint(args.run_dir / CHECKPOINT)["buffer"])
    obs, act, nxt = buffer.tensors()
    train, end = args.train, args.train + args.held
    x, y = model_data(task, obs[:train], act[:train], nxt[:train])
    hx, hy = model_data(task, obs[train:end], act[train:end], nxt[train:end])
    print(f"{task_name}: fit on transitions 0-{train}, scored on {train}-{end}")
    print("model | fit s | held-out NLL | aleatoric var | epistemic JSD | mean MSE")
    for label, name, preset in variants(get_preset(task_name, "fast"), scales, caps):
        streams = Streams.from_seed(0)
        model = make_model(name, task, preset, streams, "cpu")
        t0 = time.perf_counter()
        model.fit(x, y, streams.train)
        fit_s = time.perf_counter() - t0
        m = measure(model, hx, hy, 8, streams.measure)
        mean, _ = model.predict_all(hx, 8, streams.measure)
        mse = float(((mean.mean(0) - hy) ** 2).mean())
        print(f"{label} | {fit_s:.1f} | {m.nll:.2f} | {m.aleatoric:.3f} | {m.epistemic:.3f} | "
              f"{mse:.4f}", flush=True)


if __name__ == "__main__":
    main()
