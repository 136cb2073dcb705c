#!/usr/bin/env bash
# The checks that need a CUDA GPU, for a machine that has one but none of
# aloft's dependencies (the device machines this project is lent: nothing
# can be installed there):
# - convex_cluster_test, with TheGpuVersionEqualsTheCpuOnes required to run
#   (ALOFT_REQUIRE_CUDA=1: a missing device fails instead of skipping);
# - Table 7.1's GPU row: convex_cluster_bench BM_TaughtCorridor method 4
#   (Alg. 8 on the GPU) beside method 2 (CPU++, serial) on the same machine;
# - where compute-sanitizer is there, the 0.25 m GPU row again under its
#   memcheck and racecheck tools (out-of-bounds accesses, races on shared
#   memory): the smallest run that takes the kernel through whole corridors.
#
#   scripts/gpu_check.sh bundle   # here: builds with CUDA and benchmarks,
#                                 # packs both programs and every library
#                                 # they load but glibc's into .gpu/
#   scripts/gpu_check.sh run      # there, from the repository root with
#                                 # .gpu/ carried: logs and the bench JSON
#                                 # into $OUT (or .gpu/out)
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
  bundle)
    scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON -DALOFT_CUDA=ON
    build=${ALOFT_BUILD_DIR:-build}
    programs=("$build/tests/planners/convex_cluster_test" "$build/tests/bench/convex_cluster_bench")
    stage=$(mktemp -d)
    trap 'rm -rf "$stage"' EXIT
    mkdir -p "$stage/aloft-gpu/lib" .gpu
    cp "${programs[@]}" "$stage/aloft-gpu/"
    # glibc's own libraries stay the machine's: they must match its loader.
    ldd "${programs[@]}" | awk '/=> \// {print $3}' | sort -u |
      grep -v -E '/(libc|libm|libpthread|libdl|librt|libresolv|ld-linux-x86-64)\.so' |
      xargs -I{} cp -L {} "$stage/aloft-gpu/lib/"
    tar -C "$stage" -cf - aloft-gpu | xz -T2 -6 >.gpu/bundle.tar.xz
    ls -l .gpu/bundle.tar.xz
    ;;
  run)
    out=${OUT:-.gpu/out}
    mkdir -p "$out"
    dir=$(mktemp -d)
    trap 'rm -rf "$dir"' EXIT
    tar -C "$dir" -xJf .gpu/bundle.tar.xz
    export LD_LIBRARY_PATH="$dir/aloft-gpu/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    nvidia-smi -L || true
    # Every step runs whatever the one before it said (a device's time is
    # scarce); the exit status is the first failure's.
    status=0
    step() { "$@" || { rc=$?; echo "gpu_check: failed ($rc): $*" >&2; [ "$status" -ne 0 ] || status=$rc; }; }
    step bash -c 'set -o pipefail; ALOFT_REQUIRE_CUDA=1 "$0" 2>&1 | tee "$1"' "$dir/aloft-gpu/convex_cluster_test" \
      "$out/convex_cluster_test.log"
    step bash -c 'set -o pipefail; "$0" --benchmark_filter="BM_TaughtCorridor/.*/method:[24]/" --benchmark_out="$1/convex_cluster_gpu.json" \
      2>&1 | tee "$1/convex_cluster_bench.log"' "$dir/aloft-gpu/convex_cluster_bench" "$out"
    # A GPU row that skipped (no device after all) is a failure here.
    step bash -c '! grep -q "\"error_occurred\": true" "$0"' "$out/convex_cluster_gpu.json"
    if command -v compute-sanitizer >/dev/null; then
      for tool in memcheck racecheck; do
        step bash -c 'set -o pipefail; timeout 240 compute-sanitizer --tool "$2" --error-exitcode 1 "$0" \
          --benchmark_filter="BM_TaughtCorridor/voxel_cm:25/method:4/" 2>&1 | tail -40 | tee "$1/$2.log"' \
          "$dir/aloft-gpu/convex_cluster_bench" "$out" "$tool"
      done
    fi
    exit "$status"
    ;;
  *)
    echo "usage: scripts/gpu_check.sh bundle|run" >&2
    exit 2
    ;;
esac
