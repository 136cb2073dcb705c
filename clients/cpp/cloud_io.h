// Point-cloud files: PCD (ascii, binary), PLY (ascii, binary_little_endian)
// and plain "x y z" text. Only the x, y, z fields are read.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"

namespace aloft::client {

using Point3f = Eigen::Vector3f;

// Format chosen by extension: .pcd, .ply, anything else is text.
// INVALID_ARGUMENT naming the file and what is wrong; NOT_FOUND if unreadable.
absl::StatusOr<std::vector<Point3f>> ReadPointCloudFile(const std::string& path);

absl::StatusOr<std::vector<Point3f>> ParsePcd(const std::string& bytes);
absl::StatusOr<std::vector<Point3f>> ParsePly(const std::string& bytes);
absl::StatusOr<std::vector<Point3f>> ParseXyzText(const std::string& text);

// Writes binary little-endian PLY.
absl::Status WritePly(const std::string& path, const std::vector<Point3f>& points);

// Packs points as little-endian float32 triples, the UploadPointCloud format.
std::string PackXyzF32(const Point3f* points, std::size_t count);

}  // namespace aloft::client
