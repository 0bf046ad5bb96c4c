#!/usr/bin/env bash
# The epinet against the ensemble (float32 and the bf16 default) at the large configuration,
# background runs paused (SIGSTOP) for the duration.
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
PIDS=$(pgrep -f "runs\.(cartpole|pusher|reacher|halfcheetah)")
[ -n "$PIDS" ] && kill -STOP $PIDS
trap '[ -n "$PIDS" ] && kill -CONT $PIDS' EXIT
echo "commit $(git rev-parse --short HEAD), $(date -u +%FT%TZ), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2), $(nproc) cores"
BIG="--members 7 --hidden 200,200,200,200 --population 350 --particles 21 --horizon 15 --iterations 5"
$PY -m runs.bench --task cartpole --models ensemble,epinet $BIG --dtype float32 --repeats 3 --warmup 1 | tail -3 | sed "s/^/[big float32] /"
$PY -m runs.bench --task cartpole --models ensemble $BIG --dtype bfloat16 --repeats 3 --warmup 1 | tail -1 | sed "s/^/[big bfloat16] /"
echo "end $(date -u +%FT%TZ)"
