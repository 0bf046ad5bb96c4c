#!/usr/bin/env bash
# A planner change measured as A/B: the fast-preset ensemble rows of `runs.bench` (pusher,
# reacher3d, halfcheetah; one torch thread, --repeats 5) in BEFORE_TREE, another checkout (say
# a `git worktree` of the commit before the change), and in this tree, alternated three times
# so that the machine's drift falls on both. Run it on an otherwise idle machine: it pauses
# nothing, and whatever else runs adds to both sides' times.
#   tools/ab_trees.sh BEFORE_TREE
# PY (default: this tree's .venv/bin/python) runs both checkouts.
set -euo pipefail
[ $# -eq 1 ] || { echo "usage: tools/ab_trees.sh BEFORE_TREE" >&2; exit 2; }
BEFORE=$(realpath "$1")
cd "$(dirname "$0")/.."
HERE=$(pwd)
PY=${PY:-$HERE/.venv/bin/python}
echo "commit $(git rev-parse --short HEAD), $(date -u +%FT%TZ), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2), $(nproc) cores"
for round in 1 2 3; do
  for tree in "$BEFORE" "$HERE"; do
    tag=$(git -C "$tree" rev-parse --short HEAD)$([ "$tree" = "$HERE" ] && echo '+tree')
    for task in pusher reacher3d halfcheetah; do
      (cd "$tree" && "$PY" -m runs.bench --task $task --models ensemble --threads 1 --repeats 5) \
        | tail -1 | sed "s|^|[$round $tag $task] |"
    done
  done
done
