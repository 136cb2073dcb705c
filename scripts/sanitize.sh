#!/usr/bin/env bash
# Opt-in: builds the server and its tests with a sanitizer into its own
# build folder and runs them there.
#   scripts/sanitize.sh address   # AddressSanitizer + LeakSanitizer + UndefinedBehaviorSanitizer, build-asan/
#   scripts/sanitize.sh thread    # ThreadSanitizer, build-tsan/
#   scripts/sanitize.sh address -R contract_test   # ctest options after the kind
# Any report fails the run (halt_on_error; UBSan does not recover). Slow
# (a full instrumented build: see docs/benchmarks.md for the times and the
# last clean results), so not part of scripts/test.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
kind=${1:?usage: scripts/sanitize.sh address|thread [ctest options]}
shift
# The server, the clients it is driven by, and the tests that exercise its
# reactors, strands, stores and authentication; and the convex clusters'
# parallel rounds on CPU threads.
tests=(session_test validate_test config_test contract_test call_contract_test security_test durability_test
       redis_store_test map_growth_test aloftd_process_test convex_cluster_test)
case "$kind" in
  address)
    dir=${ALOFT_BUILD_DIR:-build-asan}
    # Eigen turns its malloc-is-aligned assumption off under ASan; Debian's
    # PCL, built without ASan, keeps it on, and a buffer it allocates and
    # aloft frees (a filter's cloud) would read as overflowing. The same
    # assumption on both sides (glibc's and ASan's malloc align to 16).
    flags="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -DEIGEN_MALLOC_ALREADY_ALIGNED=1"
    export ASAN_OPTIONS=${ASAN_OPTIONS:-halt_on_error=1:detect_leaks=1:abort_on_error=1}
    export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
    ;;
  thread)
    dir=${ALOFT_BUILD_DIR:-build-tsan}
    flags="-fsanitize=thread -fno-omit-frame-pointer"
    # Debian's gRPC, Abseil, OpenSSL and PCL are not instrumented: TSan sees
    # their memory accesses through its interceptors (memcpy, epoll) but not
    # their synchronization (their own atomics). ignore_noninstrumented_modules
    # drops interceptor accesses made from such modules; what remains is
    # suppressed by module in tests/tsan.supp, which names each and why.
    # aloft's own code is never suppressed.
    export TSAN_OPTIONS=${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1:ignore_noninstrumented_modules=1:suppressions=$PWD/tests/tsan.supp}
    ;;
  *) echo "sanitize.sh: unknown kind '$kind' (address or thread)" >&2; exit 2 ;;
esac
export ALOFT_BUILD_DIR=$dir
# The one test calibrated to wall-clock time (deadlines cut a planner's
# stages after measured durations) measures the sanitizer's slowdown, not
# the server: left out of instrumented runs.
export GTEST_FILTER=${GTEST_FILTER:--CallContractTest.APlannerStoppedByTheDeadlineAnswersBeforeIt}
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$PWD}
# Warnings stay errors in the plain build; instrumentation makes gcc's flow
# analysis see uninitialized reads that are not there (std::optional).
cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DALOFT_WERROR=OFF -DALOFT_CUDA=OFF \
  -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="$flags" -DCMAKE_SHARED_LINKER_FLAGS="$flags" >/dev/null
ninja -C "$dir" aloftd aloft "${tests[@]}"
cd "$dir"
regex=$(IFS='|'; echo "^(${tests[*]})\$")
ctest --output-on-failure --timeout 900 -j 2 -R "$regex" "$@"
