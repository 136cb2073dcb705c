# Opt-in benchmarks (-DALOFT_BUILD_BENCHMARKS=ON); results in docs/benchmarks.md.
find_package(benchmark REQUIRED)
add_executable(trajectory_bench trajectory_bench.cc)
target_link_libraries(trajectory_bench PRIVATE aloft::pipeline aloft::map benchmark::benchmark_main)
aloft_warnings(trajectory_bench)
