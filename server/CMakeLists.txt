# Proto <-> planner conversion: the one place that knows both (clients use it too).
aloft_library(convert
  SOURCES convert/convert.cc
  DEPS aloft::proto aloft::trajectory aloft::pipeline)

# Keyed configuration (defaults, YAML, overrides), for aloftd and the
# vehicle-side binaries.
aloft_library(config
  SOURCES config_keys.cc process.cc
  DEPS absl::status absl::statusor absl::strings yaml-cpp spdlog::spdlog Threads::Threads)

aloft_library(server_core
  SOURCES config.cc auth.cc worker_pool.cc session.cc metrics.cc server.cc validate.cc
          convert/session.cc convert/points.cc convert/planning.cc
          store/records.cc store/sqlite_store.cc store/redis_store.cc store/restore.cc
          service.cc rpc/call.cc rpc/session_planning.cc
          rpc/sessions.cc rpc/maps.cc rpc/planning.cc rpc/streams.cc
  DEPS aloft::config aloft::convert aloft::pipeline aloft::map spdlog::spdlog yaml-cpp
       gRPC::grpc++ gRPC::grpc++_reflection Threads::Threads
  PRIVATE_DEPS prometheus-cpp::core prometheus-cpp::pull OpenSSL::Crypto SQLite::SQLite3 ZLIB::ZLIB PkgConfig::HIREDIS)

add_executable(aloftd main.cc)
target_link_libraries(aloftd PRIVATE aloft::server_core)
aloft_warnings(aloftd)
