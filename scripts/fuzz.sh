#!/usr/bin/env bash
# libFuzzer on aloft's fuzz targets (tests/fuzz: every request message
# through an in-process aloftd, and the decoders of outside bytes), built
# with clang, AddressSanitizer and UndefinedBehaviorSanitizer into
# build-fuzz/. Each target starts from its checked-in corpus and past
# findings (tests/fuzz/corpus, tests/fuzz/regressions); what it finds is
# written to build-fuzz/findings/<target>/.
#   scripts/fuzz.sh [SECONDS per target, default 60] [TARGET...]
# Opt-in (a second, instrumented build of the server); every build replays
# the checked-in inputs as ctests (request_fuzz_replay, decoder_fuzz_replay).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(request_fuzz decoder_fuzz)
command -v clang++ >/dev/null || { echo "fuzz.sh: clang++ is not installed (Debian: clang, libfuzzer-14-dev)" >&2; exit 2; }
dir=${ALOFT_FUZZ_DIR:-build-fuzz}
flags="-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$PWD}
CC=clang CXX=clang++ cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DALOFT_BUILD_FUZZERS=ON -DALOFT_CUDA=OFF \
  -DALOFT_WERROR=OFF -DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_CXX_FLAGS="$flags" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" >/dev/null
ninja -C "$dir" "${targets[@]}"
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=0:abort_on_error=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
status=0
for target in "${targets[@]}"; do
  work="$dir/corpus/$target" findings="$dir/findings/$target"
  mkdir -p "$work" "$findings" "tests/fuzz/regressions/$target"
  echo "== $target: $seconds s"
  "$dir/tests/fuzz/$target" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=4096 -print_final_stats=1 \
    -artifact_prefix="$findings/" "$work" "tests/fuzz/corpus/$target" "tests/fuzz/regressions/$target" \
    > "$dir/$target.log" 2>&1 || status=1
  grep -E "^(stat::|#[0-9]+ *DONE)|ERROR|SUMMARY" "$dir/$target.log" | tail -12
done
find "$dir/findings" -type f 2>/dev/null | grep -q . && { echo "findings in $dir/findings/" >&2; status=1; }
exit $status
