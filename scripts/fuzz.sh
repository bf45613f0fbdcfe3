#!/usr/bin/env bash
# Coverage-guided fuzzing with libFuzzer (tests/fuzz, docs/service.md "Fuzzing"): builds the
# targets with clang (ASan + UBSan, every library instrumented) into build-fuzz/ and runs
# each on its seed corpus (tests/fuzz/corpus/<target>/, read only; new inputs are kept in
# build-fuzz/corpus/<target>/, findings in build-fuzz/findings/<target>/).
#
#   bash scripts/fuzz.sh build
#   bash scripts/fuzz.sh run SECONDS [TARGET...]   # each target (all when none is named) for SECONDS
#   bash scripts/fuzz.sh ci [SECONDS]              # build, then every target briefly (default 15 s)
#
# For each target it prints executions, coverage (edges) and features, corpus size and what
# was found; it exits non-zero when a target found a crash, a leak, a timeout or an OOM.
set -euo pipefail
cd "$(dirname "$0")/.."
DIR=${CAGE_FUZZ_BUILD_DIR:-build-fuzz}
TARGETS=(fuzz_rank_request fuzz_wire fuzz_graph_query fuzz_sparql fuzz_rdf fuzz_sg14000 fuzz_pcd fuzz_ply fuzz_png fuzz_model
  fuzz_perceive_pcd fuzz_perceive_ply fuzz_rgbd)

build() {
  bash scripts/deps.sh fuzz
  CC=clang-14 CXX=clang++-14 cmake -S . -B "$DIR" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCAGE_FUZZ=ON \
    -DCAGE_BUILD_TESTS=OFF >/dev/null
  cmake --build "$DIR" -j "${CAGE_JOBS:-$(nproc)}" --target fuzzers
}

run() {
  local seconds=$1
  shift
  local targets=("$@")
  [ ${#targets[@]} -eq 0 ] && targets=("${TARGETS[@]}")
  local failed=0
  mkdir -p "$DIR/logs"
  printf '%-18s %8s %12s %8s %8s %7s  %s\n' target seconds executions cov ft corpus found
  for t in "${targets[@]}"; do
    local work="$DIR/corpus/$t" findings="$DIR/findings/$t" log="$DIR/logs/$t.log" rc=0
    mkdir -p "$work" "$findings"
    "$DIR/fuzz/$t" -max_total_time="$seconds" -print_final_stats=1 -timeout=10 -rss_limit_mb=3072 \
      -max_len=262144 -artifact_prefix="$findings/" "$work" "tests/fuzz/corpus/$t" >"$log" 2>&1 || rc=$?
    local execs cov ft corpus found=none
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1 || true)
    cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | cut -d' ' -f2 || true)
    ft=$(grep -o 'ft: [0-9]*' "$log" | tail -1 | cut -d' ' -f2 || true)
    corpus=$(find "$work" -type f | wc -l)
    if [ "$rc" -ne 0 ]; then
      found=$(grep -m1 -oE 'ERROR: (AddressSanitizer|UndefinedBehaviorSanitizer|libFuzzer): [a-z-]+|FUZZ_CHECK failed.*|SUMMARY: .*' "$log" || echo "exit $rc")
      found="$found (see $log, $findings)"
      failed=1
    fi
    printf '%-18s %8s %12s %8s %8s %7s  %s\n' "$t" "$seconds" "${execs:-?}" "${cov:-?}" "${ft:-?}" "$corpus" "$found"
  done
  return $failed
}

case "${1:-}" in
  build) build ;;
  run) shift; run "$@" ;;
  ci) build; run "${2:-15}" ;;
  *) sed -n '2,13p' "$0"; exit 2 ;;
esac
