#!/usr/bin/env bash
# Opt-in: builds the aloftd container image from deploy/Dockerfile, starts
# aloftd in it and checks that it answers the gRPC health check. No daemon:
# Debian's buildah (chroot isolation, vfs storage) on a bookworm base made
# with debootstrap, so it runs on a plain build machine as root. The image's
# binaries are this checkout's (--build-arg BINARIES=prebuilt): built here by
# scripts/build.sh first, on bookworm like the image. Needs the Debian mirror
# (debootstrap, apt-get in the image); a few minutes.
#   scripts/image-test.sh
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${ALOFT_BUILD_DIR:-build}
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
export DEBIAN_FRONTEND=noninteractive
for tool in buildah debootstrap; do
  command -v "$tool" >/dev/null || { $sudo apt-get update -qq && $sudo apt-get install -y -qq "$tool"; }
done
bah() { $sudo buildah --storage-driver vfs "$@"; }

[ -x "$build_dir/server/aloftd" ] && [ -x "$build_dir/clients/aloft" ] || scripts/build.sh

# The base: debian:bookworm and debian:bookworm-slim both name one minbase
# root file system (the image installs what it needs on top).
if ! bah images -q localhost/debian:bookworm-slim >/dev/null 2>&1; then
  rootfs=$(mktemp -d)
  $sudo debootstrap --variant=minbase bookworm "$rootfs" http://deb.debian.org/debian >/dev/null
  ctr=$(bah from scratch)
  $sudo cp -a "$rootfs/." "$(bah mount "$ctr")/"
  bah umount "$ctr" >/dev/null
  bah commit -q "$ctr" localhost/debian:bookworm >/dev/null
  bah tag localhost/debian:bookworm localhost/debian:bookworm-slim
  bah rm "$ctr" >/dev/null
  $sudo rm -rf "$rootfs"
fi

# The context: the Dockerfile's inputs and the prebuilt binaries.
context=$(mktemp -d)
trap 'rm -rf "$context"' EXIT
mkdir -p "$context/build/server" "$context/build/clients"
cp -r deploy "$context/"
cp "$build_dir/server/aloftd" "$context/build/server/"
cp "$build_dir/clients/aloft" "$context/build/clients/"
bah bud --isolation chroot --format docker --pull=never --build-arg BINARIES=prebuilt -q \
  -f "$context/deploy/Dockerfile" -t localhost/aloft:test "$context" >/dev/null

# Start aloftd in the image (the image's own entry point and configuration,
# on a free port, its metrics on another) and probe it the way the image's
# HEALTHCHECK does. The chroot shares the host's network and processes: the
# image's aloftd is stopped by its command line (killing buildah leaves it).
port=$((20000 + RANDOM % 20000))
ctr=$(bah from localhost/aloft:test)
command="aloftd --config /etc/aloft/aloftd.yaml --listen_address=127.0.0.1:$port --metrics_address=127.0.0.1:0"
cleanup() {
  pkill -f -- "$command" 2>/dev/null || true
  [ -n "${pid:-}" ] && kill "$pid" 2>/dev/null
  bah rm "$ctr" >/dev/null 2>&1 || true
  rm -rf "$context"
}
trap cleanup EXIT
# shellcheck disable=SC2086
bah run --isolation chroot "$ctr" -- $command > "$context/aloftd.log" 2>&1 &
pid=$!
for _ in $(seq 1 100); do
  if out=$(bah run --isolation chroot "$ctr" -- aloft --server 127.0.0.1:$port --timeout 2 health 2>&1); then
    echo "image: aloftd in localhost/aloft:test answers the health check: $out"
    echo "1 passed, 0 failed"
    exit 0
  fi
  kill -0 "$pid" 2>/dev/null || break
  sleep 0.2
done
echo "image: aloftd in the image did not answer the health check; its log:"
cat "$context/aloftd.log"
echo "0 passed, 1 failed"
exit 1
