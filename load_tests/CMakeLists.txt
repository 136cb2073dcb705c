# aloft-load, the latency load generator (gRPC callback API), and its pieces.
aloft_library(load
  SOURCES histogram.cc scenario.cc workload.cc process_usage.cc runner.cc streams.cc
  DEPS aloft::client aloft::config aloft::map gRPC::grpc++ absl::status absl::statusor Threads::Threads)

add_executable(aloft-load main.cc)
target_link_libraries(aloft-load PRIVATE aloft::load)
aloft_warnings(aloft-load)
