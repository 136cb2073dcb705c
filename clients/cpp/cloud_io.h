// Point-cloud files. PCD (every encoding PCL writes: ascii, binary,
// binary_compressed) and PLY (ascii, binary little- and big-endian) are read
// with PCL's io; plain "x y z" text by aloft itself. Only the x, y, z fields
// are kept, converted to float from any numeric type the file uses.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"

namespace aloft::client {

using Point3f = Eigen::Vector3f;

// Format chosen by extension (case-insensitive): .pcd, .ply, anything else
// is text. Non-finite points, which organized clouds use for "no return",
// are dropped. NOT_FOUND if the file cannot be opened; INVALID_ARGUMENT
// naming the file and what is wrong otherwise.
absl::StatusOr<std::vector<Point3f>> ReadPointCloudFile(const std::string& path);

// Lines of "x y z" (spaces, tabs or commas; '#' comments; extra columns
// ignored).
absl::StatusOr<std::vector<Point3f>> ParseXyzText(const std::string& text);

enum class PcdEncoding { kAscii, kBinary, kBinaryCompressed };

// Writes binary little-endian PLY, or PCD in the given encoding.
absl::Status WritePly(const std::string& path, const std::vector<Point3f>& points);
absl::Status WritePcd(const std::string& path, const std::vector<Point3f>& points,
                      PcdEncoding encoding = PcdEncoding::kBinaryCompressed);

// By extension: .pcd (binary_compressed) or .ply; INVALID_ARGUMENT otherwise.
absl::Status WritePointCloudFile(const std::string& path, const std::vector<Point3f>& points);

// Packs points as little-endian float32 triples, the UploadPointCloud format.
std::string PackXyzF32(const Point3f* points, std::size_t count);

}  // namespace aloft::client
