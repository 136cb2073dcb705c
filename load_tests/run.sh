#!/usr/bin/env bash
# Runs one load scenario against a fresh aloftd, the way a user would:
#   load_tests/run.sh SCENARIO [aloft-load options ...]
#   load_tests/run.sh plan-mix --sweep --out plan-mix.json --svg plan-mix.svg
# SCENARIO is a name under load_tests/scenarios/ or a path. aloftd runs with
# its built-in configuration, worker_threads 2 and a free loopback port,
# pinned to 2 cores with taskset where the machine has more (aloft-load then
# runs on the others); aloft-load samples its CPU time and RSS during the
# measured window. Extra aloftd flags: ALOFTD_FLAGS="--queue_capacity=64".
# Prints aloft-load's summary; aloftd's log is kept in $ALOFT_LOAD_LOG (or
# a temporary folder), and the exit status is aloft-load's.
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 1 ] || { sed -n 2,12p "$0"; exit 2; }
scenario=$1
shift
[ -f "$scenario" ] || scenario=load_tests/scenarios/$scenario.yaml
[ -f "$scenario" ] || { echo "run.sh: no scenario '$1'" >&2; exit 2; }
build_dir=${ALOFT_BUILD_DIR:-build}
for bin in server/aloftd load_tests/aloft-load; do
  [ -x "$build_dir/$bin" ] || { echo "run.sh: $build_dir/$bin is missing (scripts/build.sh)" >&2; exit 2; }
done

workdir=$(mktemp -d)
log=${ALOFT_LOAD_LOG:-$workdir/aloftd.log}
server_pid=
cleanup() {
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
  fi
  [ -n "${ALOFT_LOAD_LOG:-}" ] || rm -rf "$workdir"
}
trap cleanup EXIT

server_cpus=()
load_cpus=()
if [ "$(nproc)" -gt 2 ] && command -v taskset >/dev/null; then
  server_cpus=(taskset -c 0,1)
  load_cpus=(taskset -c "2-$(($(nproc) - 1))")
fi
# shellcheck disable=SC2086
"${server_cpus[@]}" "$build_dir/server/aloftd" --listen_address=127.0.0.1:0 --port_file="$workdir/port" \
  --worker_threads=2 --log_level=warn --shutdown_grace_s=2 ${ALOFTD_FLAGS:-} 2> "$log" &
server_pid=$!
for _ in $(seq 100); do
  [ -s "$workdir/port" ] && break
  kill -0 "$server_pid" 2>/dev/null || { cat "$log" >&2; exit 1; }
  sleep 0.1
done
[ -s "$workdir/port" ] || { echo "run.sh: aloftd did not start" >&2; exit 1; }
port=$(cat "$workdir/port")
echo "aloftd pid $server_pid on 127.0.0.1:$port${server_cpus:+ (cores 0-1)}; scenario $scenario"
status=0
"${load_cpus[@]}" "$build_dir/load_tests/aloft-load" --scenario "$scenario" --server "127.0.0.1:$port" \
  --server_pid "$server_pid" "$@" || status=$?
kill -0 "$server_pid" 2>/dev/null || { echo "run.sh: aloftd died during the run" >&2; cat "$log" >&2; exit 1; }
exit $status
