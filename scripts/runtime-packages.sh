#!/usr/bin/env bash
# Prints, sorted and one a line, the Debian packages that own the shared
# libraries the given binaries load (ldd, then dpkg -S). deploy/runtime-
# packages.txt must list exactly these (runtime_packages_test checks it), so
# that the container's runtime stage cannot drift from the build.
#   scripts/runtime-packages.sh build/server/aloftd build/clients/aloft
set -euo pipefail
[ $# -gt 0 ] || { echo "usage: $0 BINARY..." >&2; exit 2; }
for binary in "$@"; do
  ldd "$binary" | awk '/=> \//{print $3} /^\t\/[^ ]+ \(/{print $1}'
done | sort -u | while read -r lib; do
  # usrmerge: dpkg records /usr/lib paths for what ldd finds under /lib;
  # every spelling of the path is asked for, in one dpkg call below.
  real=$(readlink -f "$lib")
  printf '%s\n' "$lib" "$real" "/usr$lib" "/usr$real" "${real#/usr}"
done | sort -u | { xargs dpkg -S 2>/dev/null || true; } | sed 's/:.*//' | sort -u
