#!/usr/bin/env bash
# GPU check (issue 10): the training-step and inference benchmarks on CUDA, and a check that CUDA
# results equal the CPU ones on the same inputs (float32, TF32 off, relative 1e-3: losses, predicted
# poses, gradient norms). One prepared run of at most 8 minutes; exits non-zero on a mismatch (1)
# or when it runs out of time (124). Without CUDA it says so and exits 0 after a CPU-only smoke check.
#
#   benchmarks/gpu_check.sh                  # needs a torch built with CUDA (pip install torch: CUDA wheel)
#   PYTHON=/path/to/python benchmarks/gpu_check.sh --rtol 1e-3
#
# Writes benchmarks/results/gpu_check.json (the CPU smoke check: benchmarks/results/quick/gpu_check.json).
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-}"
if [ -z "$PY" ]; then
  if [ -x .venv/bin/python ]; then PY=.venv/bin/python; else PY=python3; fi
fi
if ! "$PY" -c "import spaformer" 2>/dev/null; then
  export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}"
fi
if command -v nvidia-smi >/dev/null 2>&1; then
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
else
  echo "nvidia-smi: not found"
fi
exec timeout --signal=TERM --kill-after=10 "${GPU_CHECK_TIMEOUT:-480}" "$PY" benchmarks/gpu_check.py "$@"
