#include "server/convert/points.h"

#include <cstring>

#include "server/convert/convert.h"

namespace aloft::convert {

float ReadF32LE(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  const std::uint32_t bits = static_cast<std::uint32_t>(u[0]) | (static_cast<std::uint32_t>(u[1]) << 8) |
                             (static_cast<std::uint32_t>(u[2]) << 16) |
                             (static_cast<std::uint32_t>(u[3]) << 24);
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}

std::optional<Eigen::Isometry3d> SensorToWorld(const v1::PointCloudChunk::Header& h) {
  if (h.frame_id() != "sensor") return std::nullopt;
  const v1::Quaternion& q = h.sensor_orientation();
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).normalized().toRotationMatrix();
  t.translation() = FromProto(h.sensor_origin_m());
  return t;
}

void DecodePoints(const std::string& bytes, const std::optional<Eigen::Isometry3d>& to_world, const Box& bounds,
                  std::vector<Point3f>* out, PointCounts* counts) {
  for (std::size_t i = 0; i + 12 <= bytes.size(); i += 12) {
    Point3f p(ReadF32LE(&bytes[i]), ReadF32LE(&bytes[i + 4]), ReadF32LE(&bytes[i + 8]));
    if (to_world) p = (*to_world * p.cast<double>()).cast<float>();
    ++counts->received;
    if (!p.allFinite()) {
      ++counts->non_finite;
    } else if (!bounds.Contains(p.cast<double>())) {
      ++counts->out_of_bounds;
    } else {
      out->push_back(p);
    }
  }
}

server::PointBatch BatchOf(const v1::PointCloudChunk::Header& header, const std::vector<Point3f>& points) {
  server::PointBatch batch;
  batch.points = &points;
  if (header.has_sensor_origin_m()) batch.sensor_origin_m = FromProto(header.sensor_origin_m());
  batch.replace = header.replace();
  return batch;
}

}  // namespace aloft::convert
