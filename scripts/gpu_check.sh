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
    tar -C "$dir" -xJf .gpu/bundle.tar.xz
    export LD_LIBRARY_PATH="$dir/aloft-gpu/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    nvidia-smi -L || true
    ALOFT_REQUIRE_CUDA=1 "$dir/aloft-gpu/convex_cluster_test" 2>&1 | tee "$out/convex_cluster_test.log"
    "$dir/aloft-gpu/convex_cluster_bench" --benchmark_filter='BM_TaughtCorridor/.*/method:[24]/' \
      --benchmark_out="$out/convex_cluster_gpu.json" 2>&1 | tee "$out/convex_cluster_bench.log"
    if command -v compute-sanitizer >/dev/null; then
      for tool in memcheck racecheck; do
        timeout 240 compute-sanitizer --tool "$tool" --error-exitcode 1 "$dir/aloft-gpu/convex_cluster_bench" \
          --benchmark_filter='BM_TaughtCorridor/voxel_cm:25/method:4/' 2>&1 | tail -40 | tee "$out/$tool.log"
      done
    fi
    ;;
  *)
    echo "usage: scripts/gpu_check.sh bundle|run" >&2
    exit 2
    ;;
esac
