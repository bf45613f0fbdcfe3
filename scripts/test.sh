#!/usr/bin/env bash
# README command 2: install what is missing, build everything, run the whole test suite with ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
BUILD_DIR=${CAGE_BUILD_DIR:-build}
cd "$BUILD_DIR"
ctest --output-on-failure -j "${CAGE_JOBS:-$(nproc)}" "$@"
