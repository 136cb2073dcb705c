// The session RPCs: CreateSession, GetSession, ListSessions, DeleteSession.
// They touch the session table only, never a session's strand.
#include "absl/strings/str_cat.h"
#include "server/convert/session.h"
#include "server/rpc/call.h"
#include "server/service.h"
#include "server/validate.h"

namespace aloft::server {

using rpc::Unary;

grpc::ServerUnaryReactor* PlannerService::CreateSession(grpc::CallbackServerContext* ctx,
                                                        const grpc::ByteBuffer* raw_req, grpc::ByteBuffer* raw_resp) {
  return Unary<v1::CreateSessionRequest, v1::CreateSessionResponse>(
      *this, ctx, raw_req, raw_resp, "CreateSession", [this](auto& call) {
        if (draining_) return call.Reply(absl::UnavailableError("aloftd is shutting down"));
        if (absl::Status valid = Validate(call.request()); !valid.ok()) return call.Reply(valid);
        auto session = sessions_.Create(convert::FromProto(call.request().params()), call.log().caller);
        if (!session.ok()) return call.Reply(session.status());
        call.log().session_id = (*session)->id();
        if (store_ != nullptr) {  // durable before it is answered
          StoredSession stored{(*session)->id(), (*session)->tenant(), "", (*session)->created_unix_s(), {}};
          v1::SessionParams params;
          convert::ToProto((*session)->params(), &params);
          stored.params = params.SerializeAsString();
          if (absl::Status s = store_->PutSession(stored); !s.ok()) {
            sessions_.Delete((*session)->id(), call.log().caller).IgnoreError();
            return call.Reply(absl::Status(s.code(), absl::StrCat("the session could not be stored: ", s.message())));
          }
        }
        convert::ToProto(**session, sessions_.config().idle_ttl_s, call.response()->mutable_session());
        call.Reply(absl::OkStatus());
      });
}

grpc::ServerUnaryReactor* PlannerService::GetSession(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                     grpc::ByteBuffer* raw_resp) {
  return Unary<v1::GetSessionRequest, v1::GetSessionResponse>(
      *this, ctx, raw_req, raw_resp, "GetSession", [this](auto& call) {
        call.log().session_id = call.request().session_id();
        auto session = FindSession(call.request().session_id(), call.log().caller);
        if (!session.ok()) return call.Reply(session.status());
        convert::ToProto(**session, sessions_.config().idle_ttl_s, call.response()->mutable_session());
        call.Reply(absl::OkStatus());
      });
}

grpc::ServerUnaryReactor* PlannerService::ListSessions(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                       grpc::ByteBuffer* raw_resp) {
  return Unary<v1::ListSessionsRequest, v1::ListSessionsResponse>(
      *this, ctx, raw_req, raw_resp, "ListSessions", [this](auto& call) {
        for (const auto& s : sessions_.List(call.log().caller)) {
          convert::ToProto(*s, sessions_.config().idle_ttl_s, call.response()->add_sessions());
        }
        call.Reply(absl::OkStatus());
      });
}

grpc::ServerUnaryReactor* PlannerService::DeleteSession(grpc::CallbackServerContext* ctx,
                                                        const grpc::ByteBuffer* raw_req, grpc::ByteBuffer* raw_resp) {
  return Unary<v1::DeleteSessionRequest, v1::DeleteSessionResponse>(
      *this, ctx, raw_req, raw_resp, "DeleteSession", [this](auto& call) {
        const std::string& id = call.request().session_id();
        call.log().session_id = id;
        if (store_ != nullptr) {
          // The stored copy first: a session deleted in memory but not in
          // the store would come back at the next start.
          if (absl::Status access = FindSession(id, call.log().caller).status(); !access.ok()) {
            return call.Reply(sessions_.Delete(id, call.log().caller));  // Delete's own refusal
          }
          if (absl::Status s = store_->DeleteSession(id); !s.ok()) {
            return call.Reply(absl::Status(s.code(), absl::StrCat("the session's stored copy could not be deleted; "
                                                                  "the session is kept: ", s.message())));
          }
        }
        call.Reply(sessions_.Delete(id, call.log().caller));
      });
}

}  // namespace aloft::server
