// One validation function per request message: every check that needs no
// more than the message and its session's parameters (fixed when the
// session is created). They run on the reactor thread, before a request
// queues, so a malformed request costs no strand time; the conversions of
// server/convert/ then take the message as valid. What depends on a
// session's maps (a layer, a mission, a taught path, a pose's clearance) is
// the task's to check on the strand.
//
// Each error is INVALID_ARGUMENT (a malformed field) or OUT_OF_RANGE (a
// position outside the session's bounds), naming the field as the request
// spells it.
#pragma once

#include <string_view>

#include "absl/status/status.h"
#include "aloft/v1/planner.pb.h"
#include "planners/common/types.h"
#include "server/session.h"

namespace aloft::server {

absl::Status Validate(const v1::CreateSessionRequest& req);

// A point-cloud chunk's header (UploadPointCloud's first chunk; a Navigate
// scan's), its fields named under `field` ("header", "scan.header").
absl::Status Validate(const v1::PointCloudChunk::Header& header, std::string_view field);
// The n-th chunk (1-based) of an upload: its header when it carries one,
// and whole float32 triplets.
absl::Status Validate(const v1::PointCloudChunk& chunk, int n);

absl::Status Validate(const v1::LoadOccupancyRequest& req, const SessionParams& params);
absl::Status Validate(const v1::QueryDistanceRequest& req, const SessionParams& params);
absl::Status Validate(const v1::GetMapInfoRequest& req, const SessionParams& params);
absl::Status Validate(const v1::FindCorridorRequest& req, const SessionParams& params);
absl::Status Validate(const v1::PlanTrajectoryRequest& req, const SessionParams& params);
absl::Status Validate(const v1::OptimizeTimeRequest& req, const SessionParams& params);
absl::Status Validate(const v1::PlanRepeatRequest& req, const SessionParams& params);
absl::Status Validate(const v1::ReplanRequest& req, const SessionParams& params);
absl::Status Validate(const v1::NavigateRequest& req, const SessionParams& params);
// A Teach chunk's poses: OK, or the first bad pose's error with its index
// in *first_bad (the stream keeps the poses before it). *first_bad is the
// pose count when all are good.
absl::Status Validate(const v1::TeachChunk& chunk, const SessionParams& params, int* first_bad);

// Largest re-timed trajectory OptimizeTime produces (pieces x cells).
inline constexpr std::uint64_t kMaxTimeOptimalCells = 20000;
// Most points one QueryDistance may ask about.
inline constexpr int kMaxQueryPoints = 1'000'000;

}  // namespace aloft::server
