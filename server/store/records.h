// The payloads of a session's stored log (session_store.h): point batches
// as zlib-compressed little-endian float32 triplets with the batch's sensor
// origin and replace flag, OctoMaps as their .bt bytes, compressed. The
// decoders take untrusted bytes (a damaged file): every length is checked,
// and a payload that does not decode is INVALID_ARGUMENT / DATA_LOSS, never
// a crash.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "aloft/v1/planner.pb.h"
#include "planners/common/types.h"
#include "planners/trajectory/polynomial.h"

namespace aloft::server {

struct DecodedBatch {
  std::vector<Point3f> points;
  std::optional<Vec3> sensor_origin_m;
  bool replace = false;
};

std::string EncodePointBatch(const std::vector<Point3f>& points, const std::optional<Vec3>& sensor_origin_m,
                             bool replace);
absl::StatusOr<DecodedBatch> DecodePointBatch(const std::string& payload);

std::string EncodeOctomap(const std::string& bt_bytes);
absl::StatusOr<std::string> DecodeOctomap(const std::string& payload);

// A Teach chunk's poses, and whether it began its stream.
struct DecodedTeach {
  bool first = false;
  std::vector<Vec3> poses;
};
std::string EncodeTeach(bool first, const std::vector<Vec3>& poses);
absl::StatusOr<DecodedTeach> DecodeTeach(const std::string& payload);

// A receding-horizon mission as it began, which Replan and Navigate
// continue: by PlanTrajectory(GRADIENT) (its request, with waypoints_m the
// plan's global path) or by Navigate (planner GRADIENT or POINT_CLOUD_RRT,
// waypoints_m the straight line from the vehicle to the goal).
enum class MissionSource : std::uint8_t { kPlanTrajectory = 1, kNavigate = 2 };
struct DecodedMission {
  MissionSource source = MissionSource::kPlanTrajectory;
  v1::PlanTrajectoryRequest spec;
};
std::string EncodeMission(MissionSource source, const v1::PlanTrajectoryRequest& spec);
absl::StatusOr<DecodedMission> DecodeMission(const std::string& payload);

std::string EncodeTrajectory(const PiecewisePolynomial& trajectory);
absl::StatusOr<PiecewisePolynomial> DecodeTrajectory(const std::string& payload);

}  // namespace aloft::server
