#include "server/rpc/call.h"

#include "absl/strings/str_format.h"

namespace aloft::server::rpc {

double MsSince(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

absl::Status SerializeMessage(const google::protobuf::Message& message, grpc::ByteBuffer* out) {
  bool own_buffer = false;
  out->Clear();  // the writer asserts an empty buffer (Navigate reuses one)
  const grpc::Status s = grpc::SerializationTraits<google::protobuf::Message>::Serialize(message, out, &own_buffer);
  if (s.ok()) return absl::OkStatus();
  return absl::InternalError(absl::StrFormat("cannot serialize %s: %s", message.GetDescriptor()->full_name(),
                                             s.error_message()));
}

v1::PlanResponseEnvelope* EnvelopeOf(google::protobuf::Message* response) {
  const google::protobuf::FieldDescriptor* field = response->GetDescriptor()->FindFieldByName("envelope");
  if (field == nullptr || field->message_type() != v1::PlanResponseEnvelope::descriptor()) return nullptr;
  const google::protobuf::Reflection* reflection = response->GetReflection();
  if (!reflection->HasField(*response, field)) return nullptr;
  return static_cast<v1::PlanResponseEnvelope*>(reflection->MutableMessage(response, field));
}

std::string PlannerLabel(const google::protobuf::Message& request) {
  const google::protobuf::FieldDescriptor* field = request.GetDescriptor()->FindFieldByName("planner");
  if (field == nullptr || field->enum_type() != v1::PlannerKind_descriptor()) return "";
  const int value = request.GetReflection()->GetEnumValue(request, field);
  return value == v1::PLANNER_KIND_UNSPECIFIED ? "default" : v1::PlannerKind_Name(value);
}

std::string JobKind(const char* rpc, const google::protobuf::Message& request) {
  const std::string planner = PlannerLabel(request);
  return planner.empty() ? std::string(rpc) : absl::StrCat(rpc, "/", planner);
}

Clock::time_point SteadyDeadline(std::chrono::system_clock::time_point deadline) {
  const auto now = std::chrono::system_clock::now();
  if (deadline >= now + std::chrono::hours(24 * 365)) return Clock::time_point::max();
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(deadline - now);
}

std::size_t MaxQueued(PlannerService& service) {
  return static_cast<std::size_t>(service.sessions().config().max_queued_requests);
}

}  // namespace aloft::server::rpc
