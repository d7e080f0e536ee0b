#!/usr/bin/env bash
# MIC's compiled tick (controllers/mic_kernel.py) under numba's two checking modes:
#   NUMBA_BOUNDSCHECK=1  every array access of the compiled code bounds-checked (an out-of-range offset raises
#                        IndexError instead of reading a neighbour's memory);
#   NUMBA_DISABLE_JIT=1  the kernel's functions run as plain Python (and so does every numpy index check).
# Each mode gets its own empty NUMBA_CACHE_DIR: numba's cache index does not record the bounds-check flag, so a
# cached unchecked build would otherwise be loaded as is.
# Usage: .ci/kernel_modes.sh [python]   (default .venv/bin/python)
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${1:-.venv/bin/python}"
TESTS=(tests/test_mic_kernel.py tests/test_mic_kernel_blocks.py tests/test_fast_controllers.py tests/test_mic_kernel_euler.py
  tests/test_oic_kernel_euler.py)
cache="$(mktemp -d)"
trap 'rm -rf "$cache"' EXIT

echo "== kernel tests with NUMBA_BOUNDSCHECK=1"
NUMBA_BOUNDSCHECK=1 NUMBA_CACHE_DIR="$cache/boundscheck" MIC_PIN_JIT=1 \
  "$PY" -m pytest -q -p no:cacheprovider "${TESTS[@]}"

echo "== kernel tests with NUMBA_DISABLE_JIT=1"
NUMBA_DISABLE_JIT=1 NUMBA_CACHE_DIR="$cache/nojit" MIC_PIN_JIT=1 \
  "$PY" -m pytest -q -p no:cacheprovider "${TESTS[@]}"
