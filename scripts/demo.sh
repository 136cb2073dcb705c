#!/usr/bin/env bash
# The main job on the embedded default: builds if needed, starts aloftd on a
# free loopback port with the built-in configuration, flies the planning
# mission against it (session, forest point cloud, verified trajectory),
# then stops the server with SIGTERM and checks that it exited cleanly.
#   scripts/demo.sh [--skip-setup] [mission options, e.g. --seed 3]
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" = "--skip-setup" ]; then
  shift
else
  scripts/setup.sh
fi
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$PWD}  # cache hits across checkouts in other folders
build_dir=${ALOFT_BUILD_DIR:-build}
scripts/build.sh >/dev/null

workdir=$(mktemp -d)
port_file="$workdir/port"
"$build_dir/server/aloftd" --listen_address=127.0.0.1:0 --port_file="$port_file" \
  2> "$workdir/aloftd.log" &
server_pid=$!
cleanup() { kill "$server_pid" 2>/dev/null || true; rm -rf "$workdir"; }
trap cleanup EXIT

for _ in $(seq 100); do
  [ -s "$port_file" ] && break
  kill -0 "$server_pid" 2>/dev/null || { cat "$workdir/aloftd.log"; exit 1; }
  sleep 0.1
done
port=$(cat "$port_file")
echo "aloftd listening on 127.0.0.1:$port"
echo

status=0
"$build_dir/clients/aloft" --server "127.0.0.1:$port" mission "$@" || status=$?

kill -TERM "$server_pid"
server_status=0
wait "$server_pid" || server_status=$?
echo
echo "server log:"
sed 's/^/  /' "$workdir/aloftd.log"
if [ "$server_status" -ne 0 ]; then
  echo "aloftd exited with $server_status" >&2
  exit 1
fi
exit "$status"
