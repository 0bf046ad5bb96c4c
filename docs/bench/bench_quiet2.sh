#!/usr/bin/env bash
# Reused hidden-layer outputs: A/B in one process, then the large-configuration bench rows and
# the fast presets' ensemble rows; background runs paused (SIGSTOP) for the duration.
source "$(dirname "$0")/quiet.sh"
$PY docs/bench/scratch_ab.py 2 5 | sed "s/^/[ab 2 threads] /"
for prop in tsinf ts1; do for dt in float32 bfloat16; do
  $PY -m runs.bench --task cartpole --models ensemble $BIG --propagation $prop --dtype $dt --threads 2 --repeats 3 --warmup 1 | tail -1 | sed "s/^/[big $prop $dt] /"
done; done
for task in pusher reacher3d; do
  $PY -m runs.bench --task $task --models ensemble --repeats 5 | tail -1 | sed "s/^/[fast $task cem] /"
done
