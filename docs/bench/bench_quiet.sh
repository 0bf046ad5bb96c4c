#!/usr/bin/env bash
# Benchmarks on an otherwise idle machine: background runs paused (SIGSTOP) for the duration.
source "$(dirname "$0")/quiet.sh"
for prop in tsinf ts1; do for dt in float32 bfloat16; do
  $PY -m runs.bench --task cartpole --models ensemble $BIG --propagation $prop --dtype $dt --threads 2 --repeats 3 --warmup 1 | tail -1 | sed "s/^/[big $prop $dt] /"
done; done
$PY -m runs.bench --task cartpole --models epinet $BIG --threads 1 --repeats 3 --warmup 1 | tail -1 | sed "s/^/[big tsinf epinet] /"
for task in cartpole pusher reacher3d; do
  $PY -m runs.bench --task $task --models ensemble,epinet --repeats 5 | tail -3 | sed "s/^/[fast $task cem] /"
  $PY -m runs.bench --task $task --models ensemble --optimizer icem --repeats 5 | tail -1 | sed "s/^/[fast $task icem] /"
done
$PY docs/bench/train_cost.py
