// What aloft-load sends: the scenario's sessions, created and filled before
// a run, and one asynchronous call of each kind on gRPC's callback API (no
// thread per call), reported to the caller when it ends.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "absl/status/statusor.h"
#include "aloft/v1/planner.grpc.pb.h"
#include "load_tests/scenario.h"
#include "planners/map/forest.h"

namespace aloft::load {

using Clock = std::chrono::steady_clock;

// One finished call. A session-churn sequence reports each of its calls
// (last = false, latency from that call's send) and then itself (last =
// true, latency from the sequence's origin, code of the call that ended it).
struct CallResult {
  std::string rpc;
  grpc::StatusCode code = grpc::StatusCode::OK;
  std::string outcome;             // PlanResponseEnvelope.outcome of planning calls, else empty
  std::int64_t latency_ns = 0;     // from the origin the call was started with
  std::int64_t server_ns = -1;     // the envelope's stage timings summed (planning calls), else -1
  bool last = true;
};
using CallDone = std::function<void(const CallResult&)>;

// The route of the scenario as positions: start, the two waypoints, goal.
std::vector<Vec3> Route(const Scenario& scenario);
// The forest of session `index` (seeded by the scenario's seed and index).
Forest SessionForest(const Scenario& scenario, std::size_t index);
v1::SessionParams SessionParamsOf(const Scenario& scenario, const std::string& vehicle);

class Workload {
 public:
  // Connects (load.channels channels), creates sessions.count sessions, uploads
  // each one's forest and plans the minimum-snap trajectory OptimizeTime
  // calls re-time. Fails with the first call that fails.
  static absl::StatusOr<std::unique_ptr<Workload>> Prepare(const Scenario& scenario, const std::string& address);
  ~Workload();  // deletes the sessions it created (best effort)
  Workload(const Workload&) = delete;
  Workload& operator=(const Workload&) = delete;

  // Starts a call of `kind` on session `session` (modulo the count) and
  // returns at once; `done` runs on a gRPC thread for each result. Its
  // deadline is load.deadline_s from now; latencies count from `origin`.
  void Start(CallKind kind, std::size_t session, Clock::time_point origin, CallDone done);

  std::size_t session_count() const { return sessions_.size(); }
  const std::string& session_id(std::size_t i) const { return sessions_[i]; }
  v1::Planner::Stub& stub(std::size_t call) { return *stubs_[call % stubs_.size()]; }
  const Scenario& scenario() const { return scenario_; }
  const std::vector<std::shared_ptr<grpc::Channel>>& channels() const { return channels_; }

 private:
  explicit Workload(const Scenario& scenario) : scenario_(scenario) {}
  void StartChurn(Clock::time_point origin, CallDone done);

  const Scenario scenario_;
  std::vector<std::shared_ptr<grpc::Channel>> channels_;
  std::vector<std::unique_ptr<v1::Planner::Stub>> stubs_;
  std::vector<std::string> sessions_;
  std::vector<std::string> routes_;  // per session: its routing key (the vehicle name)
  std::vector<v1::Trajectory> min_snap_;  // per session, for OptimizeTime
  std::vector<Point3f> churn_cloud_;      // what a churned session uploads
  std::atomic<std::uint64_t> next_call_{0};  // spreads calls over the channels
  std::atomic<std::uint64_t> next_churn_{0};  // names churned sessions' vehicles
};

// Channels to `address` that do not share a connection.
std::vector<std::shared_ptr<grpc::Channel>> MakeChannels(const std::string& address, int count);
// Σ of an envelope's stage timings, in ns.
std::int64_t ServerTimeNs(const v1::PlanResponseEnvelope& envelope);

}  // namespace aloft::load
