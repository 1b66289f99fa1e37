#!/usr/bin/env bash
# Training speed on a CUDA machine: a few thousand IQL and CQL steps and 200 Preference Transformer
# steps of the paper-size configs on the GPU, steps/s printed. Takes a few minutes (10 at most).
#   deploy/gpu_check.sh [--json] [--rl-steps N] [--pt-steps N] [--device cuda:1]
# Needs the project installed in a Python whose torch has CUDA (PYTHON, else .venv, else python3).
# Record the figures in docs/experiments.md ("Training speed"), with the GPU's name.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -n "${PYTHON:-}" ]; then PY="$PYTHON"
elif [ -x .venv/bin/python ]; then PY=.venv/bin/python
else PY=python3; fi
if ! "$PY" -c 'import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)' 2>/dev/null \
   && [[ " $* " != *" --device cpu "* ]]; then
  echo "gpu_check: $PY has no torch that sees a CUDA device (install a CUDA build of torch, or set PYTHON)" >&2
  exit 2
fi
exec timeout 600 "$PY" -m services.bench.device_check "$@"
