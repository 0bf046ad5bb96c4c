#!/usr/bin/env bash
# The epinet against the ensemble (float32 and the bf16 default) at the large configuration,
# background runs paused (SIGSTOP) for the duration.
source "$(dirname "$0")/quiet.sh"
$PY -m runs.bench --task cartpole --models ensemble,epinet $BIG --dtype float32 --repeats 3 --warmup 1 | tail -3 | sed "s/^/[big float32] /"
$PY -m runs.bench --task cartpole --models ensemble $BIG --dtype bfloat16 --repeats 3 --warmup 1 | tail -1 | sed "s/^/[big bfloat16] /"
