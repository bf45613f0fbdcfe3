#!/usr/bin/env bash
# Installs the npm packages of scripts/node/package.json (exact versions, from its lock file)
# into DEST/node_modules — a folder inside the build tree; nothing from node_modules is
# committed and nothing is fetched at run time. Run by the build (CMake target cage_node_deps);
# reinstalls only when the lock file changed.
# Usage: bash scripts/npm_deps.sh DEST
set -euo pipefail
SRC="$(cd "$(dirname "$0")/node" && pwd)"
DEST=${1:?usage: npm_deps.sh DEST}
mkdir -p "$DEST"
if [ -f "$DEST/.installed.lock" ] && cmp -s "$SRC/package-lock.json" "$DEST/.installed.lock" && [ -d "$DEST/node_modules" ]; then
  exit 0
fi
cp "$SRC/package.json" "$SRC/package-lock.json" "$DEST/"
(cd "$DEST" && npm ci --no-audit --no-fund --loglevel=error)
cp "$SRC/package-lock.json" "$DEST/.installed.lock"
