#!/usr/bin/env bash
# Opt-in: builds aloft with AddressSanitizer (and LeakSanitizer) into
# build-asan/ and runs the test suite there. Slow (about 10 minutes on two
# cores), so it is not part of scripts/test.sh; run it after touching the
# server's reactors or anything that owns memory across calls.
#   scripts/asan.sh [ctest options, e.g. -R contract_test]
set -euo pipefail
cd "$(dirname "$0")/.."
export ALOFT_BUILD_DIR=${ALOFT_BUILD_DIR:-build-asan}
scripts/build.sh -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS="-fsanitize=address -fno-omit-frame-pointer" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address"
cd "$ALOFT_BUILD_DIR"
ctest --output-on-failure -j"$(nproc)" "$@"
