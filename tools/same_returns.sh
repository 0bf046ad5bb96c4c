#!/usr/bin/env bash
# Same seed, same returns, before and after a change that must not alter what runs compute:
# runs cartpole and pusher for two short trials with each model from two checkouts (say a
# `git worktree` of the commit before the change, and this tree) and compares every
# trials.csv column that is not a timing. Exit status 1 when any run differs.
#   tools/same_returns.sh OLD_CHECKOUT NEW_CHECKOUT OUT_DIR
# PY (default: this tree's .venv/bin/python) runs both checkouts.
set -euo pipefail
[ $# -eq 3 ] || { echo "usage: tools/same_returns.sh OLD_CHECKOUT NEW_CHECKOUT OUT_DIR" >&2; exit 2; }
# not realpath: the venv's python is a symlink to the base interpreter, which lacks the packages
PY=${PY:-$(cd "$(dirname "$0")/.." && pwd)/.venv/bin/python}
old=$(realpath "$1") new=$(realpath "$2") out=$(realpath -m "$3")
mkdir -p "$out"
for tree in "$old" "$new"; do
  tag=$(basename "$tree")
  for model in ensemble epinet; do
    (cd "$tree" && "$PY" -m runs.cartpole --model "$model" --trials 2 --episode-length 60 --threads 1 \
       --no-progress --no-tensorboard --out "$out/$tag" > /dev/null)
    (cd "$tree" && "$PY" -m runs.pusher --model "$model" --trials 2 --episode-length 30 --threads 1 \
       --no-progress --no-tensorboard --out "$out/$tag" > /dev/null)
  done
done
"$PY" - "$out/$(basename "$old")" "$out/$(basename "$new")" <<'PY'
import csv, json, sys
from pathlib import Path
TIMES = {"train_s", "plan_ms_per_step", "episode_s", "wall_s"}
old, new = (Path(p) for p in sys.argv[1:])

def runs(root):
    """The runs under ``root`` by (task, model): a change may rename their directories."""
    found = {}
    for d in root.iterdir():
        config = json.loads((d / "config.json").read_text())
        found[config["task"], config["model"]] = d
    return found

before, after = runs(old), runs(new)
bad = 0
for key in sorted(before):
    run = "-".join(key)
    # the columns of the older file: a change may add columns, never alter one
    rows = [list(csv.DictReader((found[key] / "trials.csv").open())) for found in (before, after)]
    diff = [(i, k) for i, (a, b) in enumerate(zip(*rows)) for k in a if k not in TIMES and a[k] != b[k]]
    same = len(rows[0]) == len(rows[1]) and not diff
    bad += not same
    print(f"{run}: {len(rows[0])} rows, returns {[r['return'] for r in rows[1]]}: "
          f"{'identical' if same else f'DIFFERENT {diff[:3]}'}")
sys.exit(1 if bad else 0)
PY
