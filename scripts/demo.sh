#!/usr/bin/env bash
# README command 1: install what is missing, build, and run the main job (`cage demo`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh --target cage
exec build/bin/cage demo "$@"
