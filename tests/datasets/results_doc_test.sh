#!/usr/bin/env bash
# docs/results.md must be what `cage eval --protocol all` prints today (issue 4: the documented
# table is reproduced exactly, seeded). Compares every line of the report between the
# "Evaluation:" header and "Best baseline:"; the wall-time line after it differs run to run.
# Usage: results_doc_test.sh CAGE_BINARY SOURCE_DIR SHARED_DIR
set -euo pipefail
cage=$1 src=$2 shared=$3
source "$(dirname "$0")/sg14000_data.sh" "$shared"
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
"$cage" eval --data "$data" --protocol all --splits 10 --jobs 2 >"$out/report.txt" 2>"$out/stderr.txt"
extract() { sed -n '/^Evaluation: /,/^Best baseline: /p' "$1"; }
extract "$out/report.txt" >"$out/now.txt"
extract "$src/docs/results.md" >"$out/doc.txt"
if [ ! -s "$out/now.txt" ]; then
  echo "cage eval printed no report:"; cat "$out/stderr.txt"; exit 1
fi
if ! diff -u "$out/doc.txt" "$out/now.txt"; then
  echo "docs/results.md is stale: regenerate it with the command at its top"
  exit 1
fi
echo "docs/results.md table reproduced: $(wc -l <"$out/now.txt") lines identical"
