#!/usr/bin/env bash
# The GPU day in one short command (the device tool takes 2,000 characters): install the
# carried wheels into .site when .gpu-wheels is there, then run tools/gpu_check.py with the
# arguments given. The device image has torch, jax, optax, numpy, matplotlib, tensorboard and
# pytest but no registry, so whatever else the code imports must come as wheels.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if compgen -G ".gpu-wheels/*.whl" > /dev/null; then
  "$PY" -m pip install --quiet --no-index --no-deps --upgrade --target .site .gpu-wheels/*.whl
fi
export PYTHONPATH="$PWD/.site:$PWD${PYTHONPATH:+:$PYTHONPATH}"
# (tools.gpu_check tells JAX to share the GPU with torch, runs.launch.models.XLA_SHARED_GPU)
missing=$("$PY" -c 'import importlib.util as u
print(" ".join(m for m in ("torch", "jax", "haiku", "optax", "gymnasium", "mujoco", "imageio",
                           "tqdm", "pytest") if u.find_spec(m) is None))')
if [ -n "$missing" ]; then
  echo "tools/gpu_check.sh: modules missing: $missing (carry their wheels in .gpu-wheels; docs/benchmarks.md, \"On a GPU\")" >&2
  exit 2
fi
exec "$PY" -m tools.gpu_check "$@"
