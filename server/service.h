// aloft.v1.Planner on gRPC's callback API. Reactor threads only parse,
// validate and enqueue; planning runs on the worker pool through each
// session's strand, and the worker finishes the call.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>
#include <spdlog/logger.h>

#include "aloft/v1/planner.grpc.pb.h"
#include "planners/common/stop_condition.h"
#include "server/config.h"
#include "server/session.h"
#include "server/worker_pool.h"

namespace aloft::server {

grpc::Status ToGrpc(const absl::Status& status);

// Deadline and cancellation of a call as a StopCondition for the planners.
StopCondition StopFromContext(grpc::CallbackServerContext* ctx);

class PlannerService final : public v1::Planner::CallbackService {
 public:
  PlannerService(const Config& config, SessionManager& sessions, WorkerPool& pool,
                 std::shared_ptr<spdlog::logger> log);

  // New calls are refused with UNAVAILABLE once draining.
  void SetDraining() { draining_ = true; }

  grpc::ServerUnaryReactor* CreateSession(grpc::CallbackServerContext* ctx,
                                          const v1::CreateSessionRequest* req,
                                          v1::CreateSessionResponse* resp) override;
  grpc::ServerUnaryReactor* GetSession(grpc::CallbackServerContext* ctx,
                                       const v1::GetSessionRequest* req,
                                       v1::GetSessionResponse* resp) override;
  grpc::ServerUnaryReactor* ListSessions(grpc::CallbackServerContext* ctx,
                                         const v1::ListSessionsRequest* req,
                                         v1::ListSessionsResponse* resp) override;
  grpc::ServerUnaryReactor* DeleteSession(grpc::CallbackServerContext* ctx,
                                          const v1::DeleteSessionRequest* req,
                                          v1::DeleteSessionResponse* resp) override;
  grpc::ServerReadReactor<v1::PointCloudChunk>* UploadPointCloud(
      grpc::CallbackServerContext* ctx, v1::UploadPointCloudResponse* resp) override;
  grpc::ServerUnaryReactor* LoadOccupancy(grpc::CallbackServerContext* ctx,
                                          const v1::LoadOccupancyRequest* req,
                                          v1::LoadOccupancyResponse* resp) override;
  grpc::ServerUnaryReactor* QueryDistance(grpc::CallbackServerContext* ctx,
                                          const v1::QueryDistanceRequest* req,
                                          v1::QueryDistanceResponse* resp) override;
  grpc::ServerUnaryReactor* GetMapInfo(grpc::CallbackServerContext* ctx,
                                       const v1::GetMapInfoRequest* req,
                                       v1::GetMapInfoResponse* resp) override;
  grpc::ServerUnaryReactor* FindCorridor(grpc::CallbackServerContext* ctx,
                                         const v1::FindCorridorRequest* req,
                                         v1::FindCorridorResponse* resp) override;
  grpc::ServerUnaryReactor* PlanTrajectory(grpc::CallbackServerContext* ctx,
                                           const v1::PlanTrajectoryRequest* req,
                                           v1::PlanTrajectoryResponse* resp) override;
  grpc::ServerUnaryReactor* OptimizeTime(grpc::CallbackServerContext* ctx,
                                         const v1::OptimizeTimeRequest* req,
                                         v1::OptimizeTimeResponse* resp) override;
  grpc::ServerReadReactor<v1::TeachChunk>* Teach(grpc::CallbackServerContext* ctx,
                                                 v1::TeachResponse* resp) override;
  grpc::ServerUnaryReactor* PlanRepeat(grpc::CallbackServerContext* ctx,
                                       const v1::PlanRepeatRequest* req,
                                       v1::PlanRepeatResponse* resp) override;
  grpc::ServerUnaryReactor* Replan(grpc::CallbackServerContext* ctx,
                                   const v1::ReplanRequest* req,
                                   v1::ReplanResponse* resp) override;
  grpc::ServerBidiReactor<v1::NavigateRequest, v1::NavigateResponse>* Navigate(
      grpc::CallbackServerContext* ctx) override;

  // Shared by the reactors of this service.
  struct CallLog {
    std::string request_id;
    const char* rpc;
    std::string session_id;
    std::chrono::steady_clock::time_point start;
  };
  CallLog BeginCall(grpc::CallbackServerContext* ctx, const char* rpc, std::string session_id);
  void EndCall(const CallLog& call, const absl::Status& status, const std::string& detail = "");

  const Config& config() const { return config_; }
  SessionManager& sessions() { return sessions_; }
  WorkerPool& pool() { return pool_; }
  bool draining() const { return draining_; }

 private:
  // Runs `work(session, maps, stop, call)` on the session's strand and
  // finishes the call with its status.
  template <typename Work>
  grpc::ServerUnaryReactor* OnSession(grpc::CallbackServerContext* ctx, const char* rpc,
                                      const std::string& session_id, Work work);
  // Finishes at once (unimplemented capabilities, draining, inline RPCs).
  grpc::ServerUnaryReactor* FinishNow(grpc::CallbackServerContext* ctx, const CallLog& call,
                                      const absl::Status& status);

  const Config config_;
  SessionManager& sessions_;
  WorkerPool& pool_;
  std::shared_ptr<spdlog::logger> log_;
  std::atomic<std::uint64_t> next_request_{1};
  std::atomic<bool> draining_{false};
};

}  // namespace aloft::server
