#!/usr/bin/env bash
# swish_approx.py with any background runs paused.
source "$(dirname "$0")/quiet.sh"
$PY docs/bench/swish_approx.py 2>&1 | grep -v Warning
