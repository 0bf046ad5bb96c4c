# Sourced by the benchmark scripts: run from the repository root, pause any background
# `runs.*` launcher (SIGSTOP) until the script exits, and print what the figures were measured on.
cd "$(dirname "${BASH_SOURCE[1]}")/../.."
PY=${PY:-.venv/bin/python}
BIG="--members 7 --hidden 200,200,200,200 --population 350 --particles 21 --horizon 15 --iterations 5"
PIDS=$(pgrep -f "runs\.(cartpole|pusher|reacher|halfcheetah)")
[ -n "$PIDS" ] && kill -STOP $PIDS
trap '[ -n "$PIDS" ] && kill -CONT $PIDS; echo "end $(date -u +%FT%TZ)"' EXIT
echo "commit $(git rev-parse --short HEAD), $(date -u +%FT%TZ), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2), $(nproc) cores"
