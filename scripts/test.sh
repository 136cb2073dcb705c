#!/usr/bin/env bash
# The test command: set-up, configure, build, run every test.
#   scripts/test.sh [--skip-setup]
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" != "--skip-setup" ]; then
  scripts/setup.sh
fi
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$PWD}  # cache hits across checkouts in other folders
scripts/build.sh
cd "${ALOFT_BUILD_DIR:-build}"
ctest --output-on-failure --timeout 300 -j 2
