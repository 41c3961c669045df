#!/usr/bin/env bash
# Monte Carlo on two processes with JAX's own distributed runtime (jax.distributed).
# Here both run on this machine (127.0.0.1); on two machines, run one command on each with
# --coordinator set to process 0's host:port and --process-id 0 or 1, and a shared --out folder
# (or copy the chunk files together before the final --resume).
set -euo pipefail
OUT=${OUT:-results/mc-two-processes}
PORT=${PORT:-12355}
ARGS=(usv-monotone --samples 8 --chunk 2 --t1 2 --out "$OUT" --quiet)
jaxne montecarlo "${ARGS[@]}" --coordinator 127.0.0.1:$PORT --num-processes 2 --process-id 0 &
jaxne montecarlo "${ARGS[@]}" --coordinator 127.0.0.1:$PORT --num-processes 2 --process-id 1
wait
# Each process wrote its own chunks (k mod 2); one more call aggregates them all.
jaxne montecarlo "${ARGS[@]}" --resume
