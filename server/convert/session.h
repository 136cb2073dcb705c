// Sessions and their map layers between the v1 messages and the server's
// types. The requests arrive validated (server/validate.h).
#pragma once

#include <cstdint>

#include "aloft/v1/planner.pb.h"
#include "planners/common/types.h"
#include "server/session.h"

namespace aloft::convert {

// Requires a known layer value (Validate(CreateSessionRequest)).
server::Layer FromProto(v1::MapLayer layer);
v1::MapLayer ToProto(server::Layer layer);

// Requires params validated by Validate(CreateSessionRequest): bounds and
// limits set, every layer known. Range checks are the session manager's
// (ValidateSessionParams), which knows the server's limits.
server::SessionParams FromProto(const v1::SessionParams& params);
// Every field set (raw_point_spacing_m as in force): what FromProto reads
// back to the same params.
void ToProto(const server::SessionParams& params, v1::SessionParams* out);
void ToProto(const server::Session& session, double idle_ttl_s, v1::SessionInfo* out);

// One layer's line of GetMapInfo.
void AddLayerInfo(v1::MapLayer layer, std::uint64_t elements, std::uint64_t memory_bytes, double last_update_s,
                  const Box& bounds, v1::GetMapInfoResponse* resp);

}  // namespace aloft::convert
