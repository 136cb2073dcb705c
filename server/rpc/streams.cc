// The streaming RPCs that fly and teach: Navigate (bidirectional: odometry
// and scans in, plans out) and Teach (a client stream of taught poses).
#include <functional>
#include <limits>
#include <optional>
#include <vector>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/common/timing.h"
#include "server/convert/convert.h"
#include "server/convert/planning.h"
#include "server/convert/points.h"
#include "server/rpc/call.h"
#include "server/rpc/session_planning.h"
#include "server/service.h"
#include "server/store/records.h"
#include "server/validate.h"

namespace aloft::server {

using rpc::BindMission;
using rpc::ClearanceFunction;
using rpc::Guarded;
using rpc::HandOff;
using rpc::JobKind;
using rpc::MaxQueued;
using rpc::NeedEsdf;
using rpc::RepeatOptionsFor;
using rpc::SerializeMessage;
using rpc::SessionDistance;
using rpc::StartMission;
using rpc::TakeOver;

namespace {

// Navigate: one request at a time, in order. Each message's scan is decoded
// off the strand, then committed to the maps and answered on the session's
// strand; the next read starts only after the answer is written, so at most
// one task or one write is outstanding and the reactor outlives both.
class NavigateReactor final : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  NavigateReactor(PlannerService* service, grpc::CallbackServerContext* ctx)
      : service_(service), ctx_(ctx), call_(service->BeginCall(ctx, "Navigate", "-")),
        t0_(std::chrono::steady_clock::now()) {
    if (absl::Status admitted = service_->Admit(call_); !admitted.ok()) {
      Done(admitted);
      return;
    }
    HandOff(this);
    StartRead(&raw_req_);
  }

  void OnReadDone(bool ok) override {
    TakeOver(this);
    if (!ok) {  // the client closed its side, or the stream broke (OnDone logs which)
      Done(absl::OkStatus());
      return;
    }
    if (absl::Status s = ParseMessage(raw_req_, &req_); !s.ok()) {
      Done(absl::InvalidArgumentError(absl::StrFormat("message %d: %s; its scan is not committed", steps_ + 1,
                                                      s.message())));
      return;
    }
    if (absl::Status s = Receive(); !s.ok()) {
      Done(s);
      return;
    }
    const absl::Status queued = session_->Schedule(
        service_->pool(), MaxQueued(*service_),
        [this](SessionMaps& maps, Rng& rng) {
          // A message still queued when the stream broke is dropped with
          // its scan: only messages of a live stream change the maps.
          if (ctx_->IsCancelled()) {
            Done(absl::CancelledError("the stream broke; its unanswered scans are not committed"));
            return;
          }
          if (absl::Status s = Guarded([&] { return Step(maps, rng); }); !s.ok()) {
            Done(s);
            return;
          }
          service_->AnswerEnvelope(call_, req_, &resp_);
          if (absl::Status s = SerializeMessage(resp_, &raw_resp_); !s.ok()) {
            Done(s);
            return;
          }
          HandOff(this);
          StartWrite(&raw_resp_);
        },
        Session::Clock::time_point::max(), JobKind("Navigate", req_));
    if (!queued.ok()) Done(queued);
  }

  void OnWriteDone(bool ok) override {
    TakeOver(this);
    if (!ok) {
      Done(absl::CancelledError("the stream broke while answering"));
      return;
    }
    ++steps_;
    req_.Clear();
    resp_.Clear();
    HandOff(this);
    StartRead(&raw_req_);
  }

  void OnDone() override {
    TakeOver(this);
    service_->EndCall(ctx_, call_, answered_, absl::StrFormat("steps=%d", steps_));
    delete this;
  }

 private:
  // Off the strand: the session (first message) and the scan's points.
  absl::Status Receive() {
    if (!session_) {
      if (req_.session_id().empty()) return absl::InvalidArgumentError("the first NavigateRequest must name the session");
      ALOFT_ASSIGN_OR_RETURN(session_, service_->FindSession(req_.session_id(), call_.caller));
      call_.session_id = req_.session_id();
    } else if (!req_.session_id().empty() && req_.session_id() != session_->id()) {
      return absl::InvalidArgumentError("a Navigate stream serves one session");
    }
    session_->Touch();
    ALOFT_RETURN_IF_ERROR(Validate(req_, session_->params()));
    points_.clear();
    counts_ = {};
    if (req_.has_scan()) {
      convert::DecodePoints(req_.scan().xyz_f32(), convert::SensorToWorld(req_.scan().header()),
                            session_->params().bounds, &points_, &counts_);
    }
    return absl::OkStatus();
  }

  // On the strand: commit the scan, update the mission, fill the answer.
  absl::Status Step(SessionMaps& maps, Rng& rng) {
    const SessionParams& params = session_->params();
    const v1::PlannerKind planner = req_.planner() == v1::PLANNER_KIND_UNSPECIFIED ? v1::GRADIENT : req_.planner();
    ALOFT_RETURN_IF_ERROR(NeedEsdf(maps, "Navigate"));
    const State odometry = convert::FromProto(req_.odometry());
    if (!points_.empty()) {
      const PointBatch batch = convert::BatchOf(req_.scan().header(), points_);
      RawAdmission admission = AdmitPoints(maps, batch);
      const std::uint64_t count_after = (batch.replace ? 0 : maps.raw.size()) + admission.fresh.size();
      ALOFT_RETURN_IF_ERROR(service_->sessions().CheckPointQuota(*session_, count_after));
      resp_.set_scan_points_merged(admission.dropped);
      CommitPoints(params, batch, std::move(admission), maps);
      session_->PublishPointCount(maps.raw.size());
    }
    const double t_s = req_.stamp_s() > 0 ? req_.stamp_s() : SecondsSince(t0_);
    if (planner == v1::TEACH_REPEAT) return RepeatStep(maps, odometry, t_s);
    if (req_.has_goal_m()) {
      const Vec3 goal = convert::FromProto(req_.goal_m());
      const bool rrt = planner == v1::POINT_CLOUD_RRT;
      if (!maps.mission || (maps.mission->global_path_m().back() - goal).norm() > 1e-9 || maps.mission_rrt != rrt) {
        // A new mission. Nothing beyond the sensor is known yet, and the
        // global path treats unknown space as free (§3.3.3): the straight
        // line; the local planner finds the way around what is seen.
        v1::PlanTrajectoryRequest spec;
        spec.set_planner(planner);
        convert::ToProto(odometry.position_m, spec.mutable_start()->mutable_position_m());
        convert::ToProto(goal, spec.mutable_goal()->mutable_position_m());
        convert::ToProto(odometry.position_m, spec.add_waypoints_m());
        convert::ToProto(goal, spec.add_waypoints_m());
        ALOFT_RETURN_IF_ERROR(StartMission(*service_, *session_, MissionSource::kNavigate, std::move(spec), maps));
      }
    }
    if (!maps.mission) return absl::InvalidArgumentError("the first NavigateRequest must carry goal_m");
    BindMission(maps, rng, params);
    ALOFT_ASSIGN_OR_RETURN(const std::unique_ptr<ObstacleDistance> distance,
                           SessionDistance(maps, params.robot_radius_m, "Navigate"));
    ALOFT_ASSIGN_OR_RETURN(HorizonStep step,
                           maps.mission->Update(t_s, odometry, *maps.esdf, *distance,
                                                ClearanceFunction(maps, params.robot_radius_m), StopFromContext(ctx_)));
    resp_.set_decision(convert::ToProto(step.decision));
    resp_.set_reason(step.reason);
    resp_.set_scan_points_accepted(points_.size());
    resp_.set_trajectory_start_s(maps.mission->trajectory_start_s());
    if (step.plan) {
      convert::ToProto(*step.plan, resp_.mutable_envelope());
      if (step.plan->outcome == Outcome::kSuccess) {
        convert::ToProto(step.plan->trajectory, resp_.mutable_trajectory());
      }
      convert::ToProto(step.local_target_m, resp_.mutable_local_target_m());
    }
    return absl::OkStatus();
  }

  // TEACH_REPEAT: the session's repeat trajectory flown; a stream's first
  // such message starts the flight (the vehicle at its start).
  absl::Status RepeatStep(SessionMaps& maps, const State& odometry, double t_s) {
    const SessionParams& params = session_->params();
    if (!maps.repeat_trajectory) {
      return absl::FailedPreconditionError(
          "Navigate(TEACH_REPEAT) flies the session's repeat trajectory: Teach a path and PlanRepeat it first");
    }
    if (!repeat_flight_ || !maps.repeat_mission) {
      ALOFT_ASSIGN_OR_RETURN(maps.repeat_mission,
                             RepeatMission::Create(*maps.repeat_trajectory,
                                                   RepeatOptionsFor(params, maps.esdf->resolution_m(), {})));
      repeat_flight_ = true;
    }
    RepeatMission& mission = *maps.repeat_mission;
    ALOFT_ASSIGN_OR_RETURN(const aloft::RepeatStep step,
                           mission.Update(t_s, odometry, *maps.esdf, ClearanceFunction(maps, params.robot_radius_m),
                                          StopFromContext(ctx_)));
    resp_.set_decision(convert::ToProto(step.decision));
    resp_.set_reason(step.reason);
    resp_.set_scan_points_accepted(points_.size());
    resp_.set_trajectory_start_s(mission.trajectory_start_s());
    if (step.whole) {
      // The rest of the flight, to the taught path's end, verified as a
      // whole on the map now (local plans spliced in).
      convert::ToProto(*step.whole, resp_.mutable_envelope());
      if (step.whole->outcome == Outcome::kSuccess) convert::ToProto(mission.trajectory(), resp_.mutable_trajectory());
      convert::ToProto(mission.goal_m(), resp_.mutable_local_target_m());
    } else if (step.replan) {
      convert::ToProto(step.replan->result, resp_.mutable_envelope());  // the plan that failed
    }
    if (step.replan) convert::ToProto(*step.replan, resp_.mutable_repeat());
    return absl::OkStatus();
  }

  void Done(const absl::Status& status) {
    answered_ = status;
    HandOff(this);
    Finish(ToGrpc(status));
  }

  bool repeat_flight_ = false;  // this stream started a TEACH_REPEAT flight
  PlannerService* service_;
  grpc::CallbackServerContext* ctx_;
  PlannerService::CallLog call_;
  std::chrono::steady_clock::time_point t0_;
  std::shared_ptr<Session> session_;
  grpc::ByteBuffer raw_req_, raw_resp_;
  v1::NavigateRequest req_;
  v1::NavigateResponse resp_;
  absl::Status answered_;
  std::vector<Point3f> points_;
  convert::PointCounts counts_;
  int steps_ = 0;
};

// Teach: a client stream of TeachChunk (the taught path, thesis §7.3.4).
// The first chunk names the session and starts a new corridor there; each
// chunk's poses are taught on the session's strand before the next chunk
// is read, so the session's corridor holds every pose taught so far and a
// stream that breaks keeps them. A bad pose (non-finite, outside the
// bounds, not traversable) ends the stream with its error, the poses
// before it kept. The half-close is answered with the corridor. At most
// one read, one task or the finish is outstanding at a time, so the
// reactor outlives each of them.
class TeachReactor final : public grpc::ServerReadReactor<grpc::ByteBuffer> {
 public:
  TeachReactor(PlannerService* service, grpc::CallbackServerContext* ctx, grpc::ByteBuffer* raw_response)
      : service_(service), ctx_(ctx), raw_response_(raw_response), call_(service->BeginCall(ctx, "Teach", "-")) {
    if (absl::Status admitted = service_->Admit(call_); !admitted.ok()) {
      Done(admitted);
      return;
    }
    HandOff(this);
    StartRead(&raw_chunk_);
  }

  void OnReadDone(bool ok) override {
    TakeOver(this);
    if (!ok) {  // the half-close, or a broken stream (whose answer goes nowhere)
      if (!session_) {
        Done(absl::InvalidArgumentError("empty Teach stream: no chunk named a session"));
        return;
      }
      Schedule([this](SessionMaps& maps) {
        v1::TeachResponse resp;
        if (maps.taught) convert::ToProto(*maps.taught, resp.mutable_envelope(), resp.mutable_corridor());
        resp.mutable_envelope()->set_request_id(call_.request_id);
        return SerializeMessage(resp, raw_response_);
      }, /*then_read=*/false);
      return;
    }
    ++chunks_;
    v1::TeachChunk chunk;
    if (absl::Status s = ParseMessage(raw_chunk_, &chunk); !s.ok()) {
      Done(absl::InvalidArgumentError(absl::StrFormat("chunk %d: %s; the poses before it are kept", chunks_, s.message())));
      return;
    }
    if (!session_) {
      if (chunk.session_id().empty()) {
        Done(absl::InvalidArgumentError("the first TeachChunk must carry the session_id"));
        return;
      }
      call_.session_id = chunk.session_id();
      absl::StatusOr<std::shared_ptr<Session>> found = service_->FindSession(chunk.session_id(), call_.caller);
      if (!found.ok()) {
        Done(found.status());
        return;
      }
      session_ = *std::move(found);
      session_->Touch();
    } else if (!chunk.session_id().empty() && chunk.session_id() != call_.session_id) {
      Done(absl::InvalidArgumentError(absl::StrFormat("chunk %d names another session", chunks_)));
      return;
    }
    // The poses before a bad one are taught, then the stream ends with
    // its error.
    int first_bad = 0;
    absl::Status bad = Validate(chunk, session_->params(), &first_bad);
    std::vector<Vec3> poses;
    for (int i = 0; i < first_bad; ++i) poses.push_back(convert::FromProto(chunk.poses(i).position_m()));
    const bool first = chunks_ == 1;
    Schedule(
        [this, poses = std::move(poses), first, bad = std::move(bad)](SessionMaps& maps) {
          return Teach(maps, poses, first, bad);
        },
        /*then_read=*/true);
  }

  void OnDone() override {
    TakeOver(this);
    service_->EndCall(ctx_, call_, answered_, absl::StrFormat("chunks=%d poses=%d", chunks_, taught_));
    delete this;
  }

 private:
  // Teaches `poses` (the chunk's up to its first bad pose), then answers
  // `bad`, that pose's error, when there is one.
  absl::Status Teach(SessionMaps& maps, const std::vector<Vec3>& poses, bool first, const absl::Status& bad) {
    ALOFT_RETURN_IF_ERROR(NeedEsdf(maps, "Teach"));
    // Stored before it is taught: a dropped stream keeps what it taught
    // across a restart too (the replay refuses the same pose, if any).
    ALOFT_RETURN_IF_ERROR(service_->Record(*session_, RecordKind::kTeach, EncodeTeach(first, poses)).status());
    const int before = taught_;
    const TeachOutcome outcome = TeachPoses(session_->params(), poses, first, maps);
    taught_ += static_cast<int>(outcome.taught);
    const auto refused = [&](std::size_t i, const absl::Status& why) {
      return absl::Status(why.code(), absl::StrFormat("chunk %d pose %d: %s; the %d poses before it are kept",
                                                      chunks_, i, why.message(), before + static_cast<int>(i)));
    };
    if (!outcome.refused.ok()) return refused(outcome.taught, outcome.refused);
    return bad.ok() ? absl::OkStatus() : refused(poses.size(), bad);
  }

  // Runs `task` on the session's strand; then the next read, or the finish.
  void Schedule(std::function<absl::Status(SessionMaps&)> task, bool then_read) {
    const absl::Status queued = session_->Schedule(
        service_->pool(), MaxQueued(*service_),
        [this, task = std::move(task), then_read](SessionMaps& maps, Rng&) {
          const absl::Status done = Guarded([&] { return task(maps); });
          if (!done.ok() || !then_read) {
            Done(done);
            return;
          }
          HandOff(this);
          StartRead(&raw_chunk_);
        },
        Session::Clock::time_point::max(), "Teach");
    if (!queued.ok()) Done(queued);
  }

  void Done(const absl::Status& status) {
    answered_ = status;
    HandOff(this);
    Finish(ToGrpc(status));
  }

  PlannerService* service_;
  grpc::CallbackServerContext* ctx_;
  grpc::ByteBuffer* raw_response_;
  PlannerService::CallLog call_;
  grpc::ByteBuffer raw_chunk_;
  std::shared_ptr<Session> session_;
  int chunks_ = 0;
  int taught_ = 0;
  absl::Status answered_;
};

}  // namespace

grpc::ServerReadReactor<grpc::ByteBuffer>* PlannerService::Teach(grpc::CallbackServerContext* ctx,
                                                                  grpc::ByteBuffer* raw_response) {
  return new TeachReactor(this, ctx, raw_response);
}

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* PlannerService::Navigate(
    grpc::CallbackServerContext* ctx) {
  return new NavigateReactor(this, ctx);
}

}  // namespace aloft::server
