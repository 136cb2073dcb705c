// Point-cloud chunks (UploadPointCloud, a Navigate scan) to the session's
// point batches: the little-endian float32 triplets decoded, moved to the
// world frame, and filtered to the finite points inside the bounds. The
// header arrives validated (Validate(PointCloudChunk::Header)).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "aloft/v1/planner.pb.h"
#include "planners/common/types.h"
#include "server/session.h"

namespace aloft::convert {

// Little-endian float32 from 4 bytes, independent of the host's byte order.
float ReadF32LE(const char* p);

// The transform of a chunk's points to the world frame: none for "world"
// (or empty), the sensor pose for "sensor".
std::optional<Eigen::Isometry3d> SensorToWorld(const v1::PointCloudChunk::Header& header);

struct PointCounts {
  std::uint64_t received = 0;
  std::uint64_t non_finite = 0;
  std::uint64_t out_of_bounds = 0;
};

// Appends the finite, in-bounds points of xyz_f32 bytes to `out`, in the
// world frame; a trailing partial triplet (validation refuses one) is
// ignored.
void DecodePoints(const std::string& bytes, const std::optional<Eigen::Isometry3d>& to_world, const Box& bounds,
                  std::vector<Point3f>* out, PointCounts* counts);

// The batch an upload's or a scan's decoded points make, as its header says
// (a scan when it has a sensor origin; replacing or not).
server::PointBatch BatchOf(const v1::PointCloudChunk::Header& header, const std::vector<Point3f>& points);

}  // namespace aloft::convert
