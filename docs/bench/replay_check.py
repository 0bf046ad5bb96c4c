"""Whether replaying a run's fits gives its checkpoint's model bit for bit.

``python docs/bench/replay_check.py RUN_DIR [THREADS]``: the checkpoint's model (the one that
planned the last trial) against :func:`runs.inspect.run_model.load_run_model` with ``trial`` = the
last trial, on THREADS torch threads (default 1: the thread count of the runs of
``docs/reproduction.md``; another count may change the sums' order). Prints the number of
arrays compared and how many differ, and the largest difference.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

from runs.inspect.run_model import load_run_model, state_arrays
from runs.launch.models import keep_xla_to_one_thread
from runs.rundir import read_trials


def main(run_dir: Path, threads: int) -> None:
    torch.set_num_threads(threads)
    if threads == 1:
        keep_xla_to_one_thread()
    last = int(read_trials(run_dir / "trials.csv")[-1]["trial"])
    _, saved = load_run_model(run_dir)
    _, replayed = load_run_model(run_dir, last)
    a, b = state_arrays(saved.get_state()), state_arrays(replayed.get_state())
    differ = [i for i, (x, y) in enumerate(zip(a, b)) if not np.array_equal(x, y)]
    worst = max((float(np.max(np.abs(a[i].astype(np.float64) - b[i].astype(np.float64))))
                 for i in differ), default=0.0)
    print(f"{run_dir}: trial {last}, {len(a)} arrays against {len(b)}, {len(differ)} differ, "
          f"largest difference {worst:.3g}")


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3):
        sys.exit("usage: python docs/bench/replay_check.py RUN_DIR [THREADS]")
    main(Path(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) == 3 else 1)
