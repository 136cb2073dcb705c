// The call machinery the RPC families share: a unary call's reactor, its
// start on the reactor thread, and its run on the session's strand. Every
// unary RPC reads as: parse -> validate (server/validate.h) -> convert and
// run on the session's strand -> convert back -> answer.
#pragma once

#include <atomic>
#include <chrono>
#include <exception>
#include <new>
#include <string>
#include <utility>

#include <grpcpp/grpcpp.h>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "server/rpc/tsan.h"
#include "server/service.h"
#include "server/validate.h"

namespace aloft::server::rpc {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0);

// Runs a task's body, turning an exception into its answer: a task must end
// in a status, whatever it meets. std::bad_alloc (a request larger than
// the memory left) is RESOURCE_EXHAUSTED; anything else INTERNAL with its
// reason. The session's strand goes on either way.
template <typename Body>
absl::Status Guarded(Body&& body) {
  try {
    return body();
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(
        "the server ran out of memory for this request; retry with a smaller one (fewer points, cells or "
        "iterations)");
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("the request failed inside the server: ", e.what()));
  } catch (...) {
    return absl::InternalError("the request failed inside the server (an unknown exception)");
  }
}

// The response as raw bytes for gRPC; INTERNAL when it does not serialize.
absl::Status SerializeMessage(const google::protobuf::Message& message, grpc::ByteBuffer* out);

// A response's planning envelope, nullptr when it has none.
v1::PlanResponseEnvelope* EnvelopeOf(google::protobuf::Message* response);

// The planner a request names (its PlannerKind `planner` field; unset
// reads "default"), "" for requests without one.
std::string PlannerLabel(const google::protobuf::Message& request);

// The kind of a request's job, for the pool's run-time estimates: the RPC,
// and the planner when the request names one ("PlanTrajectory/FMM_BEZIER").
std::string JobKind(const char* rpc, const google::protobuf::Message& request);

// A call's deadline on the steady clock; an unset one (gRPC's far future)
// is none.
Clock::time_point SteadyDeadline(std::chrono::system_clock::time_point deadline);

// The room a session's queue has for one more request.
std::size_t MaxQueued(PlannerService& service);

// One unary call: the request parsed from its bytes, the typed response,
// and the log line written at OnDone with what the client saw.
template <typename Request, typename Response>
class UnaryCall final : public grpc::ServerUnaryReactor {
 public:
  UnaryCall(PlannerService& service, grpc::CallbackServerContext* ctx, grpc::ByteBuffer* raw_response,
            const char* rpc)
      : service_(service), ctx_(ctx), raw_response_(raw_response), log_(service.BeginCall(ctx, rpc, "-")) {}

  // False, with the call answered INVALID_ARGUMENT, when the body does not
  // decode as a Request.
  bool Parse(const grpc::ByteBuffer* raw_request) {
    if (absl::Status s = ParseMessage(*raw_request, &request_); !s.ok()) {
      Reply(s);
      return false;
    }
    return true;
  }

  const Request& request() const { return request_; }
  Response* response() { return &response_; }
  grpc::CallbackServerContext* context() const { return ctx_; }
  PlannerService::CallLog& log() { return log_; }

  // Answers the call, from any thread; only the first answer counts.
  void Reply(absl::Status status, std::string detail = "") {
    if (replied_.exchange(true)) return;
    if (status.ok()) {
      service_.AnswerEnvelope(log_, request_, &response_);
      status = SerializeMessage(response_, raw_response_);
    }
    answered_ = status;
    detail_ = std::move(detail);
    HandOff(this);
    Finish(ToGrpc(status));
  }

  void OnDone() override {
    TakeOver(this);
    service_.EndCall(ctx_, log_, answered_, detail_);
    delete this;
  }

 private:
  PlannerService& service_;
  grpc::CallbackServerContext* ctx_;
  grpc::ByteBuffer* raw_response_;
  PlannerService::CallLog log_;
  Request request_;
  Response response_;
  absl::Status answered_;
  std::string detail_;
  std::atomic<bool> replied_{false};
};

// Starts a unary call: the reactor answers UNAUTHENTICATED itself without a
// valid token, INVALID_ARGUMENT when the body does not decode; otherwise `handle(call)` runs on the reactor thread
// and must answer the call (now or from a worker).
template <typename Request, typename Response, typename Handle>
grpc::ServerUnaryReactor* Unary(PlannerService& service, grpc::CallbackServerContext* ctx,
                                const grpc::ByteBuffer* raw_request, grpc::ByteBuffer* raw_response, const char* rpc,
                                Handle handle) {
  auto* call = new UnaryCall<Request, Response>(service, ctx, raw_response, rpc);
  if (!call->log().authenticated.ok()) {
    call->Reply(call->log().authenticated);  // before the body is even parsed
  } else if (call->Parse(raw_request)) {
    // What throws on the reactor thread is answered too (Reply ignores a
    // second answer, should the handler have given one).
    const absl::Status handled = Guarded([&] {
      handle(*call);
      return absl::OkStatus();
    });
    if (!handled.ok()) call->Reply(handled);
  }
  return call;
}

// The request validated against the session its request names, then
// `work(request, session, maps, rng, stop, response)` on the session's
// strand; the call is answered with its status. A request whose deadline
// passes or whose client cancels while it waits is answered without
// running.
template <typename Request, typename Response, typename Work>
void RunOnSession(PlannerService& service, UnaryCall<Request, Response>& call, Work work) {
  const std::string& session_id = call.request().session_id();
  call.log().session_id = session_id;
  if (service.draining()) return call.Reply(absl::UnavailableError("aloftd is shutting down"));
  auto session = service.FindSession(session_id, call.log().caller);
  if (!session.ok()) return call.Reply(session.status());
  if (absl::Status valid = Validate(call.request(), (*session)->params()); !valid.ok()) return call.Reply(valid);
  grpc::CallbackServerContext* ctx = call.context();
  const StopCondition stop = StopFromContext(ctx);
  const auto deadline = ctx->deadline();
  const absl::Status queued = (*session)->Schedule(
      service.pool(), MaxQueued(service),
      [&call, ctx, stop, deadline, s = *session, work = std::move(work)](SessionMaps& maps, Rng& rng) mutable {
        // The deadline first: gRPC cancels a call whose deadline passed, so
        // a cancelled call past its deadline is a deadline, not a cancel.
        if (std::chrono::system_clock::now() >= deadline) {
          call.Reply(absl::DeadlineExceededError("the deadline passed while the request waited in its session's queue"));
        } else if (ctx->IsCancelled()) {
          call.Reply(absl::CancelledError("the client cancelled the call before it ran"));
        } else {
          call.Reply(Guarded([&] { return work(call.request(), *s, maps, rng, stop, call.response()); }));
        }
      },
      SteadyDeadline(deadline), JobKind(call.log().rpc, call.request()));
  if (!queued.ok()) call.Reply(queued);
}

// A unary RPC whose whole work runs on the session its request names.
template <typename Request, typename Response, typename Work>
grpc::ServerUnaryReactor* UnaryOnSession(PlannerService& service, grpc::CallbackServerContext* ctx,
                                         const grpc::ByteBuffer* raw_request, grpc::ByteBuffer* raw_response,
                                         const char* rpc, Work work) {
  return Unary<Request, Response>(service, ctx, raw_request, raw_response, rpc,
                                  [&service, work = std::move(work)](auto& call) mutable {
                                    RunOnSession(service, call, std::move(work));
                                  });
}

}  // namespace aloft::server::rpc
