#!/usr/bin/env bash
# The ensemble planner against its matmul bound and its floor (matmuls + swish) at the large
# configuration and the fast presets, on 2 threads and on 1 (the reproduction runs' setting).
source "$(dirname "$0")/quiet.sh"
for prop in tsinf ts1; do for dt in float32 bfloat16; do
  $PY -m runs.bench --task cartpole --models ensemble $BIG --propagation $prop --dtype $dt --threads 2 --repeats 3 --warmup 1 | tail -1 | sed "s/^/[big $prop $dt] /"
done; done
for threads in 2 1; do for task in pusher reacher3d; do
  $PY -m runs.bench --task $task --models ensemble --threads $threads --repeats 5 | tail -1 | sed "s/^/[fast $task $threads threads] /"
done; done
