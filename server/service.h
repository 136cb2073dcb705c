// aloft.v1.Planner on gRPC's callback API. Reactor threads only parse,
// validate and enqueue; planning runs on the worker pool through each
// session's strand, and the worker finishes the call.
//
// Every method is registered on raw bytes (RawPlannerService) and aloftd
// parses the messages itself: gRPC's typed callback handlers answer a body
// that does not decode with UNIMPLEMENTED and an empty message, unlogged,
// and a stream's undecodable message reads as its end. Here it is
// INVALID_ARGUMENT naming the type, and logged.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>
#include <spdlog/logger.h>

#include "aloft/v1/planner.grpc.pb.h"
#include "planners/common/stop_condition.h"
#include "server/auth.h"
#include "server/config.h"
#include "server/metrics.h"
#include "server/session.h"
#include "server/store/session_store.h"
#include "server/worker_pool.h"

namespace aloft::server {

grpc::Status ToGrpc(const absl::Status& status);

// Deadline and cancellation of a call as a StopCondition for the planners.
// The planners' deadline is the call's less AnswerReserve of the time the
// call had when it arrived, so that the stages after a stopped loop (the
// best result's verification, serialization, the transport) still answer
// inside the client's deadline.
StopCondition StopFromContext(grpc::CallbackServerContext* ctx);
// The reserve for a call with `budget` to its deadline: 10 % of it, at least
// 20 ms and at most 500 ms, and never more than half of it.
std::chrono::nanoseconds AnswerReserve(std::chrono::nanoseconds budget);

// Parses a request or stream message from raw bytes. INVALID_ARGUMENT,
// naming the message type and its size, when the bytes do not decode.
absl::Status ParseMessage(const grpc::ByteBuffer& bytes, google::protobuf::Message* out);

using RawPlannerService =
    v1::Planner::WithRawCallbackMethod_CreateSession<
    v1::Planner::WithRawCallbackMethod_GetSession<
    v1::Planner::WithRawCallbackMethod_ListSessions<
    v1::Planner::WithRawCallbackMethod_DeleteSession<
    v1::Planner::WithRawCallbackMethod_UploadPointCloud<
    v1::Planner::WithRawCallbackMethod_LoadOccupancy<
    v1::Planner::WithRawCallbackMethod_QueryDistance<
    v1::Planner::WithRawCallbackMethod_GetMapInfo<
    v1::Planner::WithRawCallbackMethod_FindCorridor<
    v1::Planner::WithRawCallbackMethod_PlanTrajectory<
    v1::Planner::WithRawCallbackMethod_OptimizeTime<
    v1::Planner::WithRawCallbackMethod_Teach<
    v1::Planner::WithRawCallbackMethod_PlanRepeat<
    v1::Planner::WithRawCallbackMethod_Replan<
    v1::Planner::WithRawCallbackMethod_Navigate<
    v1::Planner::Service>>>>>>>>>>>>>>>;

class PlannerService final : public RawPlannerService {
 public:
  // `call_log`, when set, receives one JSON line per finished call.
  PlannerService(const Config& config, SessionManager& sessions, WorkerPool& pool, Metrics& metrics,
                 const Authenticator& auth, SessionStore* store, std::shared_ptr<spdlog::logger> log,
                 std::shared_ptr<spdlog::logger> call_log = nullptr);

  // New calls are refused with UNAVAILABLE once draining.
  void SetDraining() { draining_ = true; }

  grpc::ServerUnaryReactor* CreateSession(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                       grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* GetSession(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                    grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* ListSessions(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                      grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* DeleteSession(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                       grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* LoadOccupancy(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                       grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* QueryDistance(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                       grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* GetMapInfo(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                    grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* FindCorridor(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                      grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* PlanTrajectory(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                        grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* OptimizeTime(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                      grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* PlanRepeat(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                    grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* Replan(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                grpc::ByteBuffer* resp) override;
  grpc::ServerReadReactor<grpc::ByteBuffer>* UploadPointCloud(grpc::CallbackServerContext* ctx,
                                                              grpc::ByteBuffer* resp) override;
  grpc::ServerReadReactor<grpc::ByteBuffer>* Teach(grpc::CallbackServerContext* ctx, grpc::ByteBuffer* resp) override;
  grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* Navigate(grpc::CallbackServerContext* ctx) override;

  // Shared by the reactors of this service.
  struct CallLog {
    std::string request_id;
    const char* rpc;
    std::string session_id;
    std::chrono::steady_clock::time_point start;
    std::string outcome;  // a planning answer's envelope outcome
    // The call's bearer token checked (server/auth.h): OK and who it acts
    // for, or UNAUTHENTICATED, which the call answers before anything else.
    absl::Status authenticated;
    Caller caller;
  };
  // Starts a call: its request id, its log line, its authentication.
  CallLog BeginCall(grpc::CallbackServerContext* ctx, const char* rpc, std::string session_id);
  // Whether a begun stream may go on: UNAVAILABLE while draining, else
  // its authentication (a stream reactor answers this before its first
  // read).
  absl::Status Admit(const CallLog& call) const {
    if (draining_) return absl::UnavailableError("aloftd is shutting down");
    return call.authenticated;
  }
  // Logs a finished call, once, from its reactor's OnDone: by then gRPC
  // knows whether the answer reached the client. A call that the client
  // cancelled, or whose deadline passed before the answer left, is logged
  // CANCELLED or DEADLINE_EXCEEDED (what the client saw) with what the
  // server had answered.
  void EndCall(grpc::CallbackServerContext* ctx, const CallLog& call, const absl::Status& answered,
               const std::string& detail = "");
  // EndCall in two steps, for a reactor that logs after OnDone (when its
  // context is gone): what the client saw, read in OnDone, then the line.
  static absl::Status ClientView(grpc::CallbackServerContext* ctx, const absl::Status& answered);
  void LogCall(const CallLog& call, const absl::Status& seen, const std::string& detail = "");

  // A planning response's envelope: the request id stamped into it, its
  // outcome counted in the metrics (by `request`'s planner, when it names
  // one) and kept for the call's log line. Responses without one pass.
  void AnswerEnvelope(CallLog& call, const google::protobuf::Message& request, google::protobuf::Message* response);

  // The session `id` as the caller may reach it (SessionManager::Get);
  // with a shared store, a session this server does not hold is restored
  // from the store first, when the store has it (its replica died, and the
  // proxy sends its calls here now).
  absl::StatusOr<std::shared_ptr<Session>> FindSession(const std::string& id, const Caller& caller);

  // The session's stored log (session_store.h); without a store these do
  // nothing and Record answers 0. An error is UNAVAILABLE naming the store.
  absl::StatusOr<std::int64_t> Record(const Session& session, RecordKind kind, const std::string& payload);
  absl::Status Unrecord(const Session& session, std::int64_t seq);
  absl::Status CompactRecords(const Session& session, std::int64_t seq);
  SessionStore* store() const { return store_; }
  spdlog::logger& log() const { return *log_; }

  const Config& config() const { return config_; }
  SessionManager& sessions() { return sessions_; }
  Metrics& metrics() { return metrics_; }
  WorkerPool& pool() { return pool_; }
  bool draining() const { return draining_; }

 private:
  const Config config_;
  SessionManager& sessions_;
  WorkerPool& pool_;
  Metrics& metrics_;
  const Authenticator& auth_;
  SessionStore* const store_;  // nullptr: sessions live in memory only
  std::shared_ptr<spdlog::logger> log_;
  std::shared_ptr<spdlog::logger> call_log_;
  std::atomic<std::uint64_t> next_request_{1};
  std::atomic<bool> draining_{false};
};

}  // namespace aloft::server
