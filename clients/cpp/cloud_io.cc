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
#include "absl/strings/str_cat.h"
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

// PCL's PCD reader trusts its header: repeated or missing keys, or data
// shorter than the header promises, crash it (decoder_fuzz found one).
// The header is checked here first, as the PCD v0.7 format defines it:
// each key once, in order (VERSION and VIEWPOINT optional), the field lists of one length, WIDTH x HEIGHT
// = POINTS, and binary data at least as long as its points.
absl::Status CheckPcdHeader(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  const auto bad = [](const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat("not a readable PCD file: ", why));
  };
  static constexpr const char* kKeys[] = {"VERSION", "FIELDS", "SIZE",      "TYPE",   "COUNT",
                                          "WIDTH",   "HEIGHT", "VIEWPOINT", "POINTS", "DATA"};
  std::size_t next = 0, fields = 0, point_bytes = 0, points = 0, width = 0, height = 0;
  std::vector<std::size_t> sizes, counts;
  std::string data, line;
  while (next < std::size(kKeys) && std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    const std::vector<std::string> words = absl::StrSplit(line, ' ', absl::SkipWhitespace());
    // VERSION and VIEWPOINT may be left out (PCL writes both, and reads
    // files without them).
    while (!words.empty() && words[0] != kKeys[next] &&
           (std::string(kKeys[next]) == "VERSION" || std::string(kKeys[next]) == "VIEWPOINT")) {
      ++next;
    }
    if (words.empty() || words[0] != kKeys[next]) {
      return bad(absl::StrFormat("header key %s expected, got '%s'", kKeys[next], words.empty() ? "" : words[0]));
    }
    const std::vector<std::string> values(words.begin() + 1, words.end());
    const auto numbers = [&](std::vector<std::size_t>* out) {
      for (const std::string& v : values) {
        std::size_t n = 0;
        if (!absl::SimpleAtoi(v, &n)) return false;
        out->push_back(n);
      }
      return true;
    };
    const std::string key = kKeys[next++];
    if (key == "FIELDS") fields = values.size();
    if ((key == "SIZE" && !numbers(&sizes)) || (key == "COUNT" && !numbers(&counts))) {
      return bad(key + " holds a value that is not a count");
    }
    if ((key == "SIZE" || key == "TYPE" || key == "COUNT") && values.size() != fields) {
      return bad(absl::StrFormat("%s lists %d values for %d fields", key, values.size(), fields));
    }
    if ((key == "WIDTH" || key == "HEIGHT" || key == "POINTS") &&
        (values.size() != 1 || !absl::SimpleAtoi(values[0], key == "WIDTH"    ? &width
                                                            : key == "HEIGHT" ? &height
                                                                              : &points))) {
      return bad(key + " must be one count");
    }
    if (key == "DATA") data = values.empty() ? "" : values[0];
  }
  if (next < std::size(kKeys)) return bad(absl::StrFormat("the header ends before %s", kKeys[next]));
  if (fields == 0 || width > (std::size_t{1} << 32) || height > (std::size_t{1} << 32) || width * height != points) {
    return bad("WIDTH x HEIGHT must equal POINTS, with at least one field");
  }
  for (std::size_t i = 0; i < fields; ++i) {
    if (sizes[i] == 0 || sizes[i] > 8 || counts[i] == 0 || counts[i] > 1024) return bad("a field's SIZE or COUNT");
    point_bytes += sizes[i] * counts[i];
  }
  if (data != "ascii" && data != "binary" && data != "binary_compressed") {
    return bad("DATA must be ascii, binary or binary_compressed");
  }
  const std::streamoff body = in.tellg();
  in.seekg(0, std::ios::end);
  const std::streamoff left = in.tellg() - body;
  if (data == "binary" && static_cast<std::uint64_t>(left) < static_cast<std::uint64_t>(points) * point_bytes) {
    return bad(absl::StrFormat("%d points of %d bytes promised, %d bytes of data", points, point_bytes, left));
  }
  if (data == "binary_compressed" && left < 8) return bad("compressed data without its sizes");
  return absl::OkStatus();
}

absl::StatusOr<std::vector<Point3f>> ReadWithPcl(const std::string& path, bool pcd) {
  if (pcd) {
    if (absl::Status s = CheckPcdHeader(path); !s.ok()) return s;
  }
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
