// aloftd's Prometheus metrics (prometheus-cpp), served over HTTP on their
// own listener (config metrics_address) at /metrics:
//
//   grpc_server_started_total{grpc_service, grpc_method, grpc_type}
//   grpc_server_handled_total{grpc_service, grpc_method, grpc_type, grpc_code}
//   grpc_server_handling_seconds{grpc_service, grpc_method, grpc_type}  (histogram)
//     - the names and labels of gRPC's own Prometheus integrations; a call is
//       handled with the code its client saw, when its reactor is done.
//   aloft_plan_outcomes_total{grpc_method, planner, outcome}
//   aloft_plan_stage_seconds{grpc_method, planner, stage}  (histogram)
//     - every answered planning response's envelope: outcome and stage times.
//   aloft_sessions, aloft_session_points, aloft_map_memory_bytes{layer},
//   aloft_queue_waiting_requests, aloft_queue_capacity, aloft_worker_threads,
//   aloft_workers_busy, aloft_worker_busy_seconds_total, aloft_job_estimate_seconds{kind}
//     - read from the sessions and the worker pool at each scrape; worker
//       utilisation is rate(aloft_worker_busy_seconds_total) / aloft_worker_threads.
//
// prometheus-cpp stays inside metrics.cc.
#pragma once

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "aloft/v1/planner.pb.h"
#include "server/session.h"
#include "server/worker_pool.h"

namespace aloft::server {

class Metrics {
 public:
  Metrics(const SessionManager& sessions, const WorkerPool& pool, int queue_capacity);
  ~Metrics();
  Metrics(const Metrics&) = delete;
  Metrics& operator=(const Metrics&) = delete;

  // Serves /metrics on `address` (host:port; port 0 picks one).
  // UNAVAILABLE when it cannot listen there.
  absl::Status Serve(const std::string& address);
  int port() const;  // 0 when not serving

  void CallStarted(const char* method);
  void CallHandled(const char* method, absl::StatusCode code, double seconds);
  // A planning answer: its outcome and stage timings.
  void PlanAnswered(const char* method, const std::string& planner, const v1::PlanResponseEnvelope& envelope);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The gRPC call type of one of the service's methods: "unary",
// "client_stream" or "bidi_stream".
const char* GrpcType(const char* method);

}  // namespace aloft::server
