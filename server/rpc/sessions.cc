// The session RPCs: CreateSession, GetSession, ListSessions, DeleteSession.
// They touch the session table only, never a session's strand.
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
        convert::ToProto(**session, sessions_.config().idle_ttl_s, call.response()->mutable_session());
        call.Reply(absl::OkStatus());
      });
}

grpc::ServerUnaryReactor* PlannerService::GetSession(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                     grpc::ByteBuffer* raw_resp) {
  return Unary<v1::GetSessionRequest, v1::GetSessionResponse>(
      *this, ctx, raw_req, raw_resp, "GetSession", [this](auto& call) {
        call.log().session_id = call.request().session_id();
        auto session = sessions_.Get(call.request().session_id(), call.log().caller);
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
        call.log().session_id = call.request().session_id();
        call.Reply(sessions_.Delete(call.request().session_id(), call.log().caller));
      });
}

}  // namespace aloft::server
