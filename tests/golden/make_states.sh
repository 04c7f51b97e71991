#!/usr/bin/env bash
# Prepares the golden states (n = 200) with the code of the commit that recorded them.
set -euo pipefail
cd "$(dirname "$0")"
export NUMBA_NUM_THREADS=1
for s in "$@"; do
  ../../.venv/bin/beadpack prepare --series "$s" --n 200 --seed 3 -o "state_$s.h5" --quiet
done
