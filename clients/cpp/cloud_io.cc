#include "clients/cpp/cloud_io.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>

#include <pcl/PCLPointCloud2.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"

namespace aloft::client {

namespace {

// One scalar of a PCL blob as double. PCL's readers leave the data in host
// order (they swap big-endian PLY while reading), so a memcpy is the read.
template <typename T>
double Scalar(const std::uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return static_cast<double>(v);
}

absl::StatusOr<double (*)(const std::uint8_t*)> ScalarReader(const pcl::PCLPointField& f) {
  switch (f.datatype) {
    case pcl::PCLPointField::INT8: return &Scalar<std::int8_t>;
    case pcl::PCLPointField::UINT8: return &Scalar<std::uint8_t>;
    case pcl::PCLPointField::INT16: return &Scalar<std::int16_t>;
    case pcl::PCLPointField::UINT16: return &Scalar<std::uint16_t>;
    case pcl::PCLPointField::INT32: return &Scalar<std::int32_t>;
    case pcl::PCLPointField::UINT32: return &Scalar<std::uint32_t>;
    case pcl::PCLPointField::FLOAT32: return &Scalar<float>;
    case pcl::PCLPointField::FLOAT64: return &Scalar<double>;
    default:
      return absl::InvalidArgumentError(
          absl::StrFormat("field '%s' has an unsupported type (%d)", f.name, f.datatype));
  }
}

// The x, y, z fields of any numeric type out of a PCL blob; non-finite
// points dropped. (pcl::fromPCLPointCloud2 would need the file's types to be
// float already, and leaves a point at zero where they are not.)
absl::StatusOr<std::vector<Point3f>> XyzOf(const pcl::PCLPointCloud2& blob) {
  const pcl::PCLPointField* axes[3] = {nullptr, nullptr, nullptr};
  for (const auto& f : blob.fields) {
    for (int k = 0; k < 3; ++k) {
      if (f.name == std::string(1, static_cast<char>('x' + k))) axes[k] = &f;
    }
  }
  if (axes[0] == nullptr || axes[1] == nullptr || axes[2] == nullptr) {
    return absl::InvalidArgumentError("fields x, y and z are required");
  }
  double (*read[3])(const std::uint8_t*);
  for (int k = 0; k < 3; ++k) {
    auto r = ScalarReader(*axes[k]);
    if (!r.ok()) return r.status();
    read[k] = *r;
  }
  const std::size_t count = static_cast<std::size_t>(blob.width) * blob.height;
  if (blob.data.size() < static_cast<std::size_t>(blob.row_step) * blob.height) {
    return absl::InvalidArgumentError("the point data is shorter than the header says");
  }
  std::vector<Point3f> points;
  points.reserve(count);
  for (std::uint32_t row = 0; row < blob.height; ++row) {
    for (std::uint32_t col = 0; col < blob.width; ++col) {
      const std::uint8_t* p = blob.data.data() + static_cast<std::size_t>(row) * blob.row_step +
                              static_cast<std::size_t>(col) * blob.point_step;
      const Point3f v(static_cast<float>(read[0](p + axes[0]->offset)),
                      static_cast<float>(read[1](p + axes[1]->offset)),
                      static_cast<float>(read[2](p + axes[2]->offset)));
      if (v.allFinite()) points.push_back(v);
    }
  }
  return points;
}

absl::StatusOr<std::vector<Point3f>> ReadWithPcl(const std::string& path, bool pcd) {
  pcl::PCLPointCloud2 blob;
  Eigen::Vector4f origin;
  Eigen::Quaternionf orientation;
  int version = 0;
  const int rc = pcd ? pcl::PCDReader().read(path, blob, origin, orientation, version)
                     : pcl::PLYReader().read(path, blob, origin, orientation, version);
  if (rc < 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "not a readable %s file: PCL's reader failed (%d): a malformed header or truncated data",
        pcd ? "PCD" : "PLY", rc));
  }
  return XyzOf(blob);
}

pcl::PointCloud<pcl::PointXYZ> ToPcl(const std::vector<Point3f>& points) {
  pcl::PointCloud<pcl::PointXYZ> cloud;
  cloud.reserve(points.size());
  for (const Point3f& p : points) cloud.push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
  return cloud;
}

absl::Status WriteResult(int rc, const std::string& path, std::size_t points) {
  if (points == 0) return absl::InvalidArgumentError(absl::StrFormat("'%s': no points to write", path));
  if (rc < 0) return absl::PermissionDeniedError(absl::StrFormat("cannot write '%s'", path));
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::vector<Point3f>> ParseXyzText(const std::string& text) {
  std::istringstream in(text);
  std::vector<Point3f> points;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const absl::string_view body = absl::StripAsciiWhitespace(line);
    if (body.empty() || body[0] == '#') continue;
    std::vector<absl::string_view> cols = absl::StrSplit(body, absl::ByAnyChar(" \t,"), absl::SkipEmpty());
    if (cols.size() < 3) {
      return absl::InvalidArgumentError(
          absl::StrFormat("xyz: data line %d has %d columns, need 3", line_no, cols.size()));
    }
    float v[3];
    for (std::size_t k = 0; k < 3; ++k) {
      if (!absl::SimpleAtof(cols[k], &v[k])) {
        return absl::InvalidArgumentError(
            absl::StrFormat("xyz: data line %d: '%s' is not a number", line_no, cols[k]));
      }
    }
    const Point3f p(v[0], v[1], v[2]);
    if (p.allFinite()) points.push_back(p);
  }
  return points;
}

absl::StatusOr<std::vector<Point3f>> ReadPointCloudFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrFormat("cannot read '%s'", path));
  absl::StatusOr<std::vector<Point3f>> points;
  const bool pcd = absl::EndsWithIgnoreCase(path, ".pcd");
  if (pcd || absl::EndsWithIgnoreCase(path, ".ply")) {
    in.close();
    points = ReadWithPcl(path, pcd);
  } else {
    std::stringstream ss;
    ss << in.rdbuf();
    points = ParseXyzText(ss.str());
  }
  if (!points.ok()) {
    return absl::Status(points.status().code(),
                        absl::StrFormat("%s: %s", path, points.status().message()));
  }
  return points;
}

std::string PackXyzF32(const Point3f* points, std::size_t count) {
  std::string out(count * 12, '\0');
  for (std::size_t i = 0; i < count; ++i) {
    for (int k = 0; k < 3; ++k) {
      std::uint32_t bits;
      const float v = points[i][k];
      std::memcpy(&bits, &v, 4);
      for (int b = 0; b < 4; ++b) {
        out[i * 12 + static_cast<std::size_t>(k) * 4 + static_cast<std::size_t>(b)] =
            static_cast<char>((bits >> (8 * b)) & 0xff);
      }
    }
  }
  return out;
}

absl::Status WritePly(const std::string& path, const std::vector<Point3f>& points) {
  if (points.empty()) return WriteResult(0, path, 0);
  const int rc = pcl::PLYWriter().write(path, ToPcl(points), /*binary=*/true, /*use_camera=*/false);
  return WriteResult(rc, path, points.size());
}

absl::Status WritePcd(const std::string& path, const std::vector<Point3f>& points,
                      PcdEncoding encoding) {
  if (points.empty()) return WriteResult(0, path, 0);
  const pcl::PointCloud<pcl::PointXYZ> cloud = ToPcl(points);
  pcl::PCDWriter writer;
  int rc = 0;
  switch (encoding) {
    case PcdEncoding::kAscii: rc = writer.writeASCII(path, cloud, 9); break;
    case PcdEncoding::kBinary: rc = writer.writeBinary(path, cloud); break;
    case PcdEncoding::kBinaryCompressed: rc = writer.writeBinaryCompressed(path, cloud); break;
  }
  return WriteResult(rc, path, points.size());
}

absl::Status WritePointCloudFile(const std::string& path, const std::vector<Point3f>& points) {
  if (absl::EndsWithIgnoreCase(path, ".pcd")) return WritePcd(path, points);
  if (absl::EndsWithIgnoreCase(path, ".ply")) return WritePly(path, points);
  return absl::InvalidArgumentError(
      absl::StrFormat("'%s': point clouds are written as .pcd or .ply", path));
}

}  // namespace aloft::client
