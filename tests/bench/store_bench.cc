// The session store's write cost: encoding a batch (zlib), a durable
// append (SQLite WAL, synchronous=FULL: one fsync a commit), a whole
// UploadPointCloud through aloftd with and without the store, and the
// restore of a session at start-up.
//   scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON
//   build/tests/bench/store_bench --benchmark_out=tests/bench/results/store_bench.json
// The store lives in $ALOFT_BENCH_DIR (default /tmp): its disk is what an
// fsync costs.
#include <benchmark/benchmark.h>
#include <spdlog/sinks/null_sink.h>
#include <stdlib.h>

#include <cstdio>
#include <string>

#include "clients/cpp/client.h"
#include "planners/map/forest.h"
#include "server/server.h"
#include "server/store/records.h"
#include "server/store/restore.h"
#include "server/store/session_store.h"
#include "tests/server/aloftd_process.h"

namespace aloft {
namespace {

// Under $ALOFT_BENCH_DIR when set (a disk of its own), else /tmp.
std::string BenchDir() {
  const char* dir = std::getenv("ALOFT_BENCH_DIR");
  return testing_process::MakeTempDir("store-bench", dir ? dir : "/tmp");
}

// A forest's surface points: what a vehicle's prior map upload looks like.
std::vector<Point3f> Cloud(std::size_t n) {
  ForestOptions fo;
  fo.bounds = {Vec3(0, 0, 0), Vec3(50, 50, 5)};
  fo.pillar_count = 400;
  fo.max_height_m = 5.0;
  fo.surface_spacing_m = 0.05;
  Rng rng(3);
  std::vector<Point3f> cloud = GenerateForest(fo, rng).cloud;
  cloud.resize(std::min(n, cloud.size()));
  return cloud;
}

// A session over Cloud's volume at 0.2 m.
v1::SessionParams ForestParams() {
  v1::SessionParams params;
  params.mutable_bounds()->mutable_max_m()->set_x(50);
  params.mutable_bounds()->mutable_max_m()->set_y(50);
  params.mutable_bounds()->mutable_max_m()->set_z(5);
  params.set_resolution_m(0.2);
  params.set_robot_radius_m(0.3);
  params.mutable_limits()->set_max_speed_mps(2);
  params.mutable_limits()->set_max_acceleration_mps2(2);
  return params;
}

void BM_EncodeBatch(benchmark::State& state) {
  const std::vector<Point3f> points = Cloud(static_cast<std::size_t>(state.range(0)));
  std::size_t bytes = 0;
  for (auto _ : state) bytes = server::EncodePointBatch(points, std::nullopt, false).size();
  state.counters["points"] = static_cast<double>(points.size());
  state.counters["stored_bytes_per_point"] = static_cast<double>(bytes) / static_cast<double>(points.size());
}
BENCHMARK(BM_EncodeBatch)->Arg(10'000)->Arg(100'000)->Arg(1'000'000)->Unit(benchmark::kMillisecond);

void BM_DurableAppend(benchmark::State& state) {
  const std::string dir = BenchDir();
  auto store = server::OpenSqliteStore(dir + "/s.db");
  if (!store.ok()) return state.SkipWithError(std::string(store.status().message()).c_str());
  (*store)->PutSession({"s-bench", "", "", 1.0, {}}).IgnoreError();
  const std::string payload =
      server::EncodePointBatch(Cloud(static_cast<std::size_t>(state.range(0))), std::nullopt, false);
  for (auto _ : state) {
    auto seq = (*store)->Append("s-bench", server::RecordKind::kPoints, payload);
    if (!seq.ok()) return state.SkipWithError(std::string(seq.status().message()).c_str());
  }
  state.counters["payload_bytes"] = static_cast<double>(payload.size());
  testing_process::RemoveTempDir(dir);
}
BENCHMARK(BM_DurableAppend)->Arg(0)->Arg(10'000)->Arg(100'000)->Unit(benchmark::kMillisecond);

// A whole upload (a fresh session each time: the same map work every
// iteration) through an in-process aloftd over loopback; arg 1: stored.
void BM_UploadRpc(benchmark::State& state) {
  const std::string dir = BenchDir();
  std::vector<std::string> overrides = {"listen_address=127.0.0.1:0"};
  if (state.range(1) == 1) overrides.push_back("store.sqlite_path=" + dir + "/s.db");
  auto config = server::ParseConfig("", overrides);
  auto server = server::AloftServer::Start(*config, std::make_shared<spdlog::logger>(
                                                        "bench", std::make_shared<spdlog::sinks::null_sink_mt>()));
  if (!server.ok()) return state.SkipWithError(std::string(server.status().message()).c_str());
  client::Client client = client::Client::Connect("127.0.0.1:" + std::to_string((*server)->port()));
  const std::vector<Point3f> points = Cloud(static_cast<std::size_t>(state.range(0)));
  v1::SessionParams params = ForestParams();
  for (auto _ : state) {
    state.PauseTiming();
    auto session = client.CreateSession(params);
    state.ResumeTiming();
    auto up = client.UploadPoints(session->session_id(), points);
    if (!up.ok()) return state.SkipWithError(std::string(up.status().message()).c_str());
    state.PauseTiming();
    client.DeleteSession(session->session_id()).IgnoreError();
    state.ResumeTiming();
  }
  state.counters["points"] = static_cast<double>(points.size());
  (*server)->Shutdown(std::chrono::seconds(0));
  testing_process::RemoveTempDir(dir);
}
BENCHMARK(BM_UploadRpc)
    ->Args({100'000, 0})
    ->Args({100'000, 1})
    ->Args({1'000'000, 0})
    ->Args({1'000'000, 1})
    ->ArgNames({"points", "stored"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Start-up: LoadAll and the replay of one session (raw points and ESDF).
void BM_Restore(benchmark::State& state) {
  const std::string dir = BenchDir();
  auto store = server::OpenSqliteStore(dir + "/s.db");
  if (!store.ok()) return state.SkipWithError(std::string(store.status().message()).c_str());
  v1::SessionParams params = ForestParams();
  params.add_layers(v1::MAP_LAYER_RAW_POINTS);
  params.add_layers(v1::MAP_LAYER_ESDF);
  (*store)->PutSession({"s-bench", "", params.SerializeAsString(), 1.0, {}}).IgnoreError();
  const std::vector<Point3f> points = Cloud(static_cast<std::size_t>(state.range(0)));
  (*store)->Append("s-bench", server::RecordKind::kPoints, server::EncodePointBatch(points, std::nullopt, false))
      .IgnoreError();
  spdlog::logger log("bench", std::make_shared<spdlog::sinks::null_sink_mt>());
  for (auto _ : state) {
    server::SessionManager sessions(server::SessionConfig{}, 1);
    auto report = server::RestoreSessions(**store, sessions, log);
    if (!report.ok() || report->sessions != 1) return state.SkipWithError("restore failed");
  }
  state.counters["points"] = static_cast<double>(points.size());
  testing_process::RemoveTempDir(dir);
}
BENCHMARK(BM_Restore)->Arg(100'000)->Arg(1'000'000)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace aloft
