#!/usr/bin/env bash
# The epinet planning in float32 and with bfloat16 base matmuls, beside the bf16 ensemble, at the
# fast presets: on one core (torch and XLA one thread each, as the reproduction runs plan) and
# with the bench's default threads; background runs paused (SIGSTOP) for the duration.
source "$(dirname "$0")/quiet.sh"
ONE="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
for task in pusher halfcheetah; do
  XLA_FLAGS="$ONE" $PY -m runs.bench --task $task --models ensemble --threads 1 --repeats 3 | tail -1 | sed "s/^/[$task 1 core] /"
  for dt in float32 bfloat16; do
    XLA_FLAGS="$ONE" $PY -m runs.bench --task $task --models epinet --dtype $dt --threads 1 --repeats 3 | tail -1 | sed "s/^/[$task 1 core] /"
  done
done
for dt in float32 bfloat16; do
  $PY -m runs.bench --task pusher --models epinet --dtype $dt --repeats 3 | tail -1 | sed "s/^/[pusher default threads] /"
done
