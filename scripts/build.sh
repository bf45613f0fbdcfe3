#!/usr/bin/env bash
# Configures and builds CAGE into ./build (Release). Extra arguments go to cmake --build.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh
BUILD_DIR=${CAGE_BUILD_DIR:-build}
JOBS=${CAGE_JOBS:-$(nproc)}
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD_DIR" -j "$JOBS" "$@"
