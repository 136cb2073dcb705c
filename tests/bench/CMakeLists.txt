# Opt-in benchmarks (-DALOFT_BUILD_BENCHMARKS=ON); results in docs/benchmarks.md.
find_package(benchmark REQUIRED)
add_executable(trajectory_bench trajectory_bench.cc)
target_link_libraries(trajectory_bench PRIVATE aloft::pipeline aloft::map benchmark::benchmark_main)
aloft_warnings(trajectory_bench)

add_executable(solver_bench solver_bench.cc)
target_link_libraries(solver_bench PRIVATE aloft::solver aloft::trajectory aloft_test_ipopt benchmark::benchmark_main)
aloft_warnings(solver_bench)

add_executable(time_optimal_bench time_optimal_bench.cc)
target_link_libraries(time_optimal_bench PRIVATE aloft::pipeline aloft::optimize aloft::server_core aloft::client benchmark::benchmark_main)
aloft_warnings(time_optimal_bench)

add_executable(map_bench map_bench.cc)
target_link_libraries(map_bench PRIVATE aloft::map benchmark::benchmark_main)
aloft_warnings(map_bench)

add_executable(fmm_bezier_bench fmm_bezier_bench.cc)
target_link_libraries(fmm_bezier_bench PRIVATE aloft::pipeline aloft::map benchmark::benchmark_main)
aloft_warnings(fmm_bezier_bench)

add_executable(point_cloud_rrt_bench point_cloud_rrt_bench.cc)
target_link_libraries(point_cloud_rrt_bench PRIVATE aloft::pipeline aloft::map benchmark::benchmark_main)
aloft_warnings(point_cloud_rrt_bench)

add_executable(gradient_bench gradient_bench.cc)
target_link_libraries(gradient_bench PRIVATE aloft::pipeline aloft::map benchmark::benchmark_main)
aloft_warnings(gradient_bench)

# Closed-loop flights (minutes): flight_bench --missions N --planners gradient,rrt
add_executable(flight_bench flight_bench.cc)
target_link_libraries(flight_bench PRIVATE aloft::sim aloft::server_core)
aloft_warnings(flight_bench)

add_executable(limits_bench limits_bench.cc)
target_link_libraries(limits_bench PRIVATE aloft::pipeline aloft::map benchmark::benchmark_main)
aloft_warnings(limits_bench)

add_executable(convex_cluster_bench convex_cluster_bench.cc)
target_link_libraries(convex_cluster_bench PRIVATE aloft::sim aloft::pipeline benchmark::benchmark_main)
if(ALOFT_HAVE_CUDA)
  target_link_libraries(convex_cluster_bench PRIVATE aloft::corridor_cuda)
endif()
aloft_warnings(convex_cluster_bench)

add_executable(store_bench store_bench.cc)
target_link_libraries(store_bench PRIVATE aloft::server_core aloft::client aloft::map benchmark::benchmark_main)
aloft_warnings(store_bench)
