#!/usr/bin/env bash
# The main job on the embedded default: builds if needed, then flies a
# closed-loop mission on loopback with the three processes a vehicle would
# run: aloftd (built-in configuration, a free port), aloft-sim (a PX4-like
# quadrotor in a seeded forest the planner has never seen, lockstep) and
# aloft-bridge (deploy/bridge-sim.yaml: MAVLink to the simulator, depth
# frames in, one Navigate stream to aloftd). Prints the mission summary:
# the simulator's ground truth (reached, collisions, flight time, speed,
# tracking) and the bridge's side (replans and their latency over the wire,
# uplink before and after the PCL filter). Fails unless the goal was
# reached without a collision and every process exited cleanly. The link
# between the bridge and aloftd is what a deployment runs: TLS with a
# throwaway CA (scripts/make-test-pki.sh) and a bearer token made for the
# run, of which aloftd keeps only the SHA-256 (docs/security.md).
#   scripts/demo.sh [--skip-setup] [--seed N] [--planner gradient|point_cloud_rrt]
# The planning walk-through without flight stays available as
# `build/clients/aloft --server HOST:PORT mission`.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" = "--skip-setup" ]; then
  shift
else
  scripts/setup.sh
fi
seed=3
planner=gradient
while [ $# -gt 0 ]; do
  case "$1" in
    --seed) seed=$2; shift 2 ;;
    --planner) planner=$2; shift 2 ;;
    *) echo "demo.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$PWD}  # cache hits across checkouts in other folders
build_dir=${ALOFT_BUILD_DIR:-build}
scripts/build.sh >/dev/null

workdir=$(mktemp -d)
pids=()
cleanup() {
  for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done
  rm -rf "$workdir"
}
trap cleanup EXIT

scripts/make-test-pki.sh "$workdir/pki"
openssl rand -hex 32 > "$workdir/token"
chmod 600 "$workdir/token"
printf 'tokens:\n  - tenant: demo\n    sha256: %s\n' \
  "$(tr -d '\n' < "$workdir/token" | sha256sum | cut -d' ' -f1)" > "$workdir/tokens.yaml"

"$build_dir/server/aloftd" --listen_address=127.0.0.1:0 --port_file="$workdir/port" \
  --tls.cert_file="$workdir/pki/server.pem" --tls.key_file="$workdir/pki/server.key" \
  --auth.tokens_file="$workdir/tokens.yaml" 2> "$workdir/aloftd.log" &
server_pid=$!
pids+=("$server_pid")
for _ in $(seq 100); do
  [ -s "$workdir/port" ] && break
  kill -0 "$server_pid" 2>/dev/null || { cat "$workdir/aloftd.log"; exit 1; }
  sleep 0.1
done
port=$(cat "$workdir/port")
echo "aloftd listening on 127.0.0.1:$port (TLS, bearer token)"

"$build_dir/clients/aloft-bridge" --config deploy/bridge-sim.yaml --server_address "127.0.0.1:$port" \
  --link.ca_file="$workdir/pki/ca.pem" --link.token_file="$workdir/token" \
  --planner "$planner" > "$workdir/bridge.json" 2> "$workdir/bridge.log" &
bridge_pid=$!
pids+=("$bridge_pid")
echo "aloft-bridge: MAVLink on 127.0.0.1:14540, sensors on 127.0.0.1:14600, planner $planner"
echo "aloft-sim: short forest, seed $seed, lockstep; flying..."
echo

status=0
"$build_dir/clients/aloft-sim" --world short --seed "$seed" --lockstep true --max_flight_s 90 \
  > "$workdir/sim.json" 2> "$workdir/sim.log" || status=$?

kill -TERM "$bridge_pid"
bridge_status=0
wait "$bridge_pid" || bridge_status=$?
kill -TERM "$server_pid"
server_status=0
wait "$server_pid" || server_status=$?

echo "mission summary"
echo "  ground truth (aloft-sim):  $(cat "$workdir/sim.json")"
echo "  link (aloft-bridge):       $(cat "$workdir/bridge.json")"
echo
echo "logs (last lines):"
for name in sim bridge aloftd; do
  echo "  $name:"
  tail -n 8 "$workdir/$name.log" | sed 's/^/    /'
done
if [ "$status" -ne 0 ] || [ "$bridge_status" -ne 0 ] || [ "$server_status" -ne 0 ]; then
  echo "a process failed: aloft-sim $status, aloft-bridge $bridge_status, aloftd $server_status" >&2
  exit 1
fi
grep -q '"reached": true' "$workdir/sim.json" || { echo "the goal was not reached" >&2; exit 1; }
grep -q '"collisions": 0,' "$workdir/sim.json" || { echo "the vehicle collided" >&2; exit 1; }
