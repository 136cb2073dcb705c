#!/usr/bin/env bash
# deploy/runtime-packages.txt lists exactly the Debian packages that own the
# shared libraries of the built aloftd and aloft (scripts/runtime-packages.sh):
# a dependency added to the build and not to the image fails here, not in
# the container at start-up.
#   tests/deploy/runtime_packages_test.sh SOURCE_DIR ALOFTD ALOFT
set -euo pipefail
source_dir=$1
shift
listed=$(grep -vE '^\s*(#|$)' "$source_dir/deploy/runtime-packages.txt" | sort -u)
derived=$("$source_dir/scripts/runtime-packages.sh" "$@")
if [ "$listed" != "$derived" ]; then
  echo "deploy/runtime-packages.txt differs from what the binaries load (< listed, > derived):"
  diff <(echo "$listed") <(echo "$derived") || true
  exit 1
fi
echo "runtime packages: $(echo "$derived" | wc -l) listed, all loaded by the binaries and none missing"
echo "1 passed, 0 failed"
