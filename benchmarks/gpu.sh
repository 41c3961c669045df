#!/usr/bin/env bash
# The GPU benchmarks on one GPU machine, in under 8 minutes (issue 18, item 3):
#   benchmarks/gpu.sh            install the CUDA jax wheel and jaxne from PyPI, then measure
#   WHEELS=DIR benchmarks/gpu.sh  install from a folder of wheels instead (a machine without PyPI)
# Writes benchmarks/results.json "gpu" (the device named) and prints the README's GPU table;
# `python -m benchmarks --gpu --readme` then puts that table in the README.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
pip_from=()
if [[ -n "${WHEELS:-}" ]]; then pip_from=(--no-index --find-links "$WHEELS"); fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
if ! python -c "import jax, sys; sys.exit(jax.default_backend() != 'gpu')" 2>/dev/null; then
  pip install -q "${pip_from[@]}" -U "jax[cuda12]"
fi
# jaxne itself (cvxpy and clarabel come with it: the batch section certifies the scenario's NE)
pip install -q "${pip_from[@]}" --no-build-isolation -e . || pip install -q "${pip_from[@]}" -e .
python -c "import jax; print('jax', jax.__version__, jax.devices())"
left=$(( 470 - ($(date +%s) - start) ))
if (( left < 100 )); then
  echo "gpu.sh: the installs took $(( $(date +%s) - start )) s, leaving too little of 8 minutes to measure" >&2
  exit 1
fi
# the measuring budget: what the installs left of 8 minutes, less 50 s for set-up and writing
timeout "$left" python -m benchmarks --gpu --budget "$(( left - 50 ))"
echo "gpu.sh: $(( $(date +%s) - start )) s"
