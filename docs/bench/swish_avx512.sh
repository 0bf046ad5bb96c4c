#!/usr/bin/env bash
# swish_avx512.py with any background runs paused.
source "$(dirname "$0")/quiet.sh"
$PY docs/bench/swish_avx512.py
