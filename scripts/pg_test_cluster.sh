#!/usr/bin/env bash
# A throwaway PostgreSQL cluster for the tests (docs/knowledge-graph.md, "PostgreSQL"):
# initdb + pg_ctl in a temporary folder, listening on a Unix socket in that folder only (no
# TCP), removed again by `stop`. ctest starts it once before the tests that need it and stops
# it after them (tests/CMakeLists.txt, fixture "postgres"); a test binary run by hand starts
# its own (tests/postgres_test_cluster.h).
#
#   bash scripts/pg_test_cluster.sh start STATE   # STATE: "ok SOCKET_DIR PORT", "absent WHY" or "failed WHY"
#   bash scripts/pg_test_cluster.sh stop STATE
#
# initdb refuses to run as root: as root the cluster belongs to the `postgres` user (runuser).
# Where PostgreSQL is not installed, `start` writes "absent ..." and succeeds: the tests then
# skip saying why, or fail with CAGE_REQUIRE_DATA=1 (CI, where scripts/deps.sh installed it).
# Where it is installed but the cluster cannot be started, `start` writes "failed ..." and
# fails, and so does every test that needs it (a broken set-up is never a skip).
set -uo pipefail
cmd=${1:-}
state=${2:-}
if [ -z "$cmd" ] || [ -z "$state" ]; then
  echo "usage: $0 start|stop STATE_FILE" >&2
  exit 2
fi
port=5432

absent() {
  echo "absent $*" > "$state"
  echo "pg_test_cluster: PostgreSQL is not installed: $*" >&2
  exit 0
}

failed() {
  echo "failed $*" > "$state"
  echo "pg_test_cluster: could not start PostgreSQL: $*" >&2
  exit 1
}

as_owner() {
  if [ "$(id -u)" -eq 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi
}

stop_cluster() {
  [ -f "$state" ] || return 0
  read -r status dir _ < "$state" || true
  if [ "${status:-}" = ok ] && [ -d "${dir:-}/data" ]; then
    as_owner "$bindir/pg_ctl" -D "$dir/data" -m immediate -w stop >/dev/null 2>&1 || true
  fi
  if [ "${status:-}" = ok ] && [ -n "${dir:-}" ] && [ -d "$dir" ]; then rm -rf "$dir"; fi
  rm -f "$state"
}

bindir=""
if command -v pg_config >/dev/null 2>&1 && [ -x "$(pg_config --bindir 2>/dev/null)/initdb" ]; then
  bindir=$(pg_config --bindir)
else
  for d in /usr/lib/postgresql/*/bin; do
    if [ -x "$d/initdb" ]; then bindir=$d; fi
  done
fi

case "$cmd" in
  stop)
    if [ -n "$bindir" ]; then stop_cluster; else rm -f "$state"; fi
    exit 0
    ;;
  start) ;;
  *)
    echo "usage: $0 start|stop STATE_FILE" >&2
    exit 2
    ;;
esac

[ -n "$bindir" ] || absent "initdb not found (install postgresql-15: bash scripts/deps.sh)"
if [ "$(id -u)" -eq 0 ] && ! id postgres >/dev/null 2>&1; then
  failed "running as root and there is no postgres user to own the cluster"
fi
stop_cluster  # a cluster left by an interrupted run
dir=$(mktemp -d /tmp/cage_pg.XXXXXX) || failed "cannot create a temporary folder"
chmod 755 "$dir"
if [ "$(id -u)" -eq 0 ]; then chown postgres "$dir"; fi
if ! as_owner "$bindir/initdb" -D "$dir/data" -U postgres -A trust -E UTF8 --no-locale --no-sync \
    >"$dir/initdb.log" 2>&1; then
  reason=$(tail -3 "$dir/initdb.log" | tr '\n' ' ')
  rm -rf "$dir"
  failed "initdb failed: $reason"
fi
# Unix socket only: listen_addresses='' (no TCP), the socket in $dir.
if ! as_owner "$bindir/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 60 \
    -o "-c listen_addresses='' -c unix_socket_directories='$dir' -c port=$port -c max_connections=200" \
    start >/dev/null 2>&1; then
  reason=$(tail -3 "$dir/server.log" 2>/dev/null | tr '\n' ' ')
  rm -rf "$dir"
  failed "the server did not start: $reason"
fi
echo "ok $dir $port" > "$state"
echo "pg_test_cluster: PostgreSQL running on the socket in $dir (port $port, no TCP)" >&2
