// PlannerService's shared parts: the call log, the answer's envelope, the
// stop condition of a call. Its RPCs live in server/rpc/ by family:
// sessions.cc, maps.cc, planning.cc, streams.cc.
#include "server/service.h"

#include <algorithm>

#include <spdlog/spdlog.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/json.h"
#include "server/rpc/call.h"
#include "server/store/restore.h"

namespace aloft::server {

using rpc::Clock;
using rpc::EnvelopeOf;
using rpc::MsSince;
using rpc::PlannerLabel;
using rpc::SteadyDeadline;

grpc::Status ToGrpc(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  // absl and gRPC share their code numbering.
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

absl::Status ParseMessage(const grpc::ByteBuffer& bytes, google::protobuf::Message* out) {
  grpc::ByteBuffer copy(bytes);  // Deserialize consumes its buffer; the copy shares the slices
  const std::size_t size = copy.Length();
  const grpc::Status s = grpc::SerializationTraits<google::protobuf::Message>::Deserialize(&copy, out);
  if (s.ok()) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrFormat(
      "the message (%d bytes) does not decode as %s: it is not the protobuf encoding of that type", size,
      out->GetDescriptor()->full_name()));
}

std::chrono::nanoseconds AnswerReserve(std::chrono::nanoseconds budget) {
  using namespace std::chrono_literals;
  const auto tenth = std::chrono::duration_cast<std::chrono::nanoseconds>(budget / 10);
  return std::min<std::chrono::nanoseconds>(budget / 2, std::clamp<std::chrono::nanoseconds>(tenth, 20ms, 500ms));
}

StopCondition StopFromContext(grpc::CallbackServerContext* ctx) {
  StopCondition stop = StopCondition::Cancelled([ctx] { return ctx->IsCancelled(); });
  const Clock::time_point deadline = SteadyDeadline(ctx->deadline());
  if (deadline != Clock::time_point::max()) {
    const auto budget = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - Clock::now());
    stop = stop | StopCondition::Deadline(deadline - AnswerReserve(budget));
  }
  return stop;
}

PlannerService::PlannerService(const Config& config, SessionManager& sessions, WorkerPool& pool, Metrics& metrics,
                               const Authenticator& auth, SessionStore* store, std::shared_ptr<spdlog::logger> log,
                               std::shared_ptr<spdlog::logger> call_log)
    : config_(config),
      sessions_(sessions),
      pool_(pool),
      metrics_(metrics),
      auth_(auth),
      store_(store),
      log_(std::move(log)),
      call_log_(std::move(call_log)) {}

absl::StatusOr<std::shared_ptr<Session>> PlannerService::FindSession(const std::string& id, const Caller& caller) {
  absl::StatusOr<std::shared_ptr<Session>> found = sessions_.Get(id, caller);
  if (found.ok() || found.status().code() != absl::StatusCode::kNotFound || store_ == nullptr || !store_->shared()) {
    return found;
  }
  absl::StatusOr<std::optional<StoredSession>> stored = store_->Load(id);
  if (!stored.ok()) return stored.status();
  if (!stored->has_value()) return found;
  absl::StatusOr<std::shared_ptr<Session>> restored = RestoreSession(**stored, sessions_);
  if (restored.ok()) {
    log_->info("session {} restored from {} ({} records, {} points)", id, store_->Describe(),
               (*stored)->records.size(), (*restored)->point_count());
  } else if (restored.status().code() != absl::StatusCode::kAlreadyExists) {  // a concurrent call restored it
    log_->error("session {} not restored from {}: {}", id, store_->Describe(), std::string(restored.status().message()));
    return restored.status();
  }
  return sessions_.Get(id, caller);  // the tenant's check, on the restored session
}

absl::StatusOr<std::int64_t> PlannerService::Record(const Session& session, RecordKind kind,
                                                    const std::string& payload) {
  if (store_ == nullptr) return 0;
  return store_->Append(session.id(), kind, payload);
}

absl::Status PlannerService::Unrecord(const Session& session, std::int64_t seq) {
  if (store_ == nullptr || seq == 0) return absl::OkStatus();
  return store_->Remove(session.id(), seq);
}

absl::Status PlannerService::CompactRecords(const Session& session, std::int64_t seq) {
  if (store_ == nullptr || seq == 0) return absl::OkStatus();
  return store_->Compact(session.id(), seq);
}

void PlannerService::AnswerEnvelope(CallLog& call, const google::protobuf::Message& request,
                                    google::protobuf::Message* response) {
  v1::PlanResponseEnvelope* envelope = EnvelopeOf(response);
  if (envelope == nullptr) return;
  envelope->set_request_id(call.request_id);
  call.outcome = v1::Outcome_Name(envelope->outcome());
  metrics_.PlanAnswered(call.rpc, PlannerLabel(request), *envelope);
}

PlannerService::CallLog PlannerService::BeginCall(grpc::CallbackServerContext* ctx, const char* rpc,
                                                  std::string session_id) {
  CallLog call{"", rpc, std::move(session_id), Clock::now(), "", absl::OkStatus(), Caller{}};
  const auto& md = ctx->client_metadata();
  if (const auto it = md.find("x-request-id"); it != md.end() && it->second.size() <= 64) {
    call.request_id.assign(it->second.data(), it->second.size());
  } else {
    call.request_id = absl::StrFormat("r%06d", next_request_.fetch_add(1));
  }
  ctx->AddInitialMetadata("x-request-id", call.request_id);
  if (auth_.enabled()) {
    std::string authorization;
    const auto it = md.find("authorization");
    if (it != md.end()) authorization.assign(it->second.data(), it->second.size());
    const double now_unix_s =
        std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
    absl::StatusOr<Caller> caller = auth_.Authenticate(it == md.end() ? nullptr : &authorization, now_unix_s);
    if (caller.ok()) {
      call.caller = *std::move(caller);
    } else {
      call.authenticated = caller.status();
    }
  }
  log_->debug("[{}] {} session={} started", call.request_id, call.rpc, call.session_id);
  metrics_.CallStarted(rpc);
  return call;
}

absl::Status PlannerService::ClientView(grpc::CallbackServerContext* ctx, const absl::Status& answered) {
  if (!ctx->IsCancelled()) return answered;
  // The answer did not reach the client: say what the client got instead.
  const std::string what = answered.ok() ? std::string("OK") : absl::StatusCodeToString(answered.code());
  const std::string how = absl::StrFormat("(the server answered %s%s%s)", what, answered.ok() ? "" : ": ",
                                          answered.message());
  if (std::chrono::system_clock::now() >= ctx->deadline()) {
    return absl::DeadlineExceededError("the call's deadline passed before the answer reached the client " + how);
  }
  return absl::CancelledError("the client cancelled the call or its connection closed " + how);
}

void PlannerService::LogCall(const CallLog& call, const absl::Status& seen, const std::string& detail) {
  const double ms = MsSince(call.start);
  metrics_.CallHandled(call.rpc, seen.code(), ms * 1e-3);
  if (call_log_) {
    call_log_->info(
        "{{\"ts\": {:.6f}, \"request_id\": {}, \"tenant\": {}, \"session\": {}, \"method\": {}, \"code\": {}, "
        "\"duration_ms\": {:.3f}, \"outcome\": {}, \"message\": {}}}",
        static_cast<double>(std::chrono::duration_cast<std::chrono::microseconds>(
                                std::chrono::system_clock::now().time_since_epoch())
                                .count()) *
            1e-6,
        JsonString(call.request_id), JsonString(call.caller.tenant), JsonString(call.session_id), JsonString(call.rpc),
        JsonString(seen.ok() ? "OK" : absl::StatusCodeToString(seen.code())), ms, JsonString(call.outcome),
        JsonString(seen.ok() ? detail : std::string(seen.message())));
  }
  // With authentication, the line names the tenant the call acted for.
  const std::string who = call.caller.tenant.empty() ? "" : absl::StrCat(" tenant=", call.caller.tenant);
  if (seen.ok()) {
    log_->info("[{}] {}{} session={} OK {:.2f} ms{}{}", call.request_id, call.rpc, who, call.session_id, ms,
               detail.empty() ? "" : " ", detail);
  } else {
    log_->warn("[{}] {}{} session={} {} {:.2f} ms: {}{}{}", call.request_id, call.rpc, who, call.session_id,
               absl::StatusCodeToString(seen.code()), ms, std::string(seen.message()), detail.empty() ? "" : "; ",
               detail);
  }
}

void PlannerService::EndCall(grpc::CallbackServerContext* ctx, const CallLog& call, const absl::Status& answered,
                             const std::string& detail) {
  LogCall(call, ClientView(ctx, answered), detail);
}

}  // namespace aloft::server
