#!/usr/bin/env bash
# A planner change measured as A/B: the fast-preset ensemble rows of `runs.bench` (pusher,
# reacher3d, halfcheetah; one torch thread) in BEFORE, another checkout (say a `git worktree`
# of the commit before the change), and in this tree, alternated three times so that the
# machine's drift falls on both; background runs paused (SIGSTOP) for the duration.
# Usage: docs/bench/ab_trees.sh BEFORE_TREE
BEFORE=$(realpath "$1")
source "$(dirname "$0")/quiet.sh"
HERE=$(pwd)
for round in 1 2 3; do
  for tree in "$BEFORE" "$HERE"; do
    for task in pusher reacher3d halfcheetah; do
      (cd "$tree" && "$HERE/$PY" -m runs.bench --task $task --models ensemble --threads 1 --repeats 5) \
        | tail -1 | sed "s|^|[$round $(git -C "$tree" rev-parse --short HEAD)$([ "$tree" = "$HERE" ] && echo '+tree') $task] |"
    done
  done
done
