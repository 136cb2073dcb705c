#include "clients/bridge/sensor_stream.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace aloft::bridge {

namespace {

constexpr std::size_t kHeaderBytes = 124;
constexpr std::uint8_t kVersion = 1;

// Little-endian writes and reads (the hosts aloft runs on are
// little-endian; memcpy keeps it free of alignment rules).
template <typename T>
void Put(std::vector<std::uint8_t>& out, std::size_t at, T v) {
  std::memcpy(out.data() + at, &v, sizeof(T));
}
template <typename T>
T Get(const std::vector<std::uint8_t>& in, std::size_t at) {
  T v;
  std::memcpy(&v, in.data() + at, sizeof(T));
  return v;
}

// The sender cuts a payload into equal slices (the last shorter), so that
// the receiver places each by its index alone.
std::size_t SliceBytes(std::size_t total, std::size_t chunks) { return chunks > 1 ? (total + chunks - 1) / chunks : total; }

}  // namespace

std::vector<std::uint16_t> ToMillimetres(const DepthImage& image) {
  std::vector<std::uint16_t> mm(image.depth.size(), 0);
  for (std::size_t i = 0; i < mm.size(); ++i) {
    const double m = image.depth[i] * image.metres_per_unit;
    if (std::isfinite(m) && m > 0 && m < 65.5355) mm[i] = static_cast<std::uint16_t>(std::lround(m * 1000.0));
  }
  return mm;
}

std::vector<std::vector<std::uint8_t>> EncodeSensorFrame(const SensorFrame& f, std::size_t max_datagram) {
  std::vector<std::uint8_t> payload;
  if (f.kind == SensorFrame::Kind::kDepthMillimetres) {
    payload.resize(f.depth_mm.size() * 2);
    std::memcpy(payload.data(), f.depth_mm.data(), payload.size());
  } else {
    payload.resize(f.points.size() * 12);
    for (std::size_t i = 0; i < f.points.size(); ++i) std::memcpy(payload.data() + 12 * i, f.points[i].data(), 12);
  }
  const std::size_t room = std::max<std::size_t>(1, max_datagram - kHeaderBytes);
  const std::size_t chunks = std::max<std::size_t>(1, (payload.size() + room - 1) / room);
  const std::size_t slice = SliceBytes(payload.size(), chunks);
  const Eigen::Quaterniond q(f.world_from_sensor.rotation());
  const Eigen::Vector3d t = f.world_from_sensor.translation();
  std::vector<std::vector<std::uint8_t>> out;
  for (std::size_t c = 0; c < chunks; ++c) {
    const std::size_t begin = c * slice, end = std::min(payload.size(), begin + slice);
    std::vector<std::uint8_t> d(kHeaderBytes + (end - begin));
    std::memcpy(d.data(), "ALSF", 4);
    Put<std::uint8_t>(d, 4, kVersion);
    Put<std::uint8_t>(d, 5, static_cast<std::uint8_t>(f.kind));
    Put<std::uint16_t>(d, 6, static_cast<std::uint16_t>(chunks));
    Put<std::uint16_t>(d, 8, static_cast<std::uint16_t>(c));
    Put<std::uint32_t>(d, 12, f.frame);
    Put<std::uint32_t>(d, 16, static_cast<std::uint32_t>(payload.size()));
    Put<double>(d, 20, f.stamp_s);
    const double pose[7] = {t.x(), t.y(), t.z(), q.w(), q.x(), q.y(), q.z()};
    std::memcpy(d.data() + 28, pose, sizeof(pose));
    Put<std::uint32_t>(d, 84, static_cast<std::uint32_t>(f.intrinsics.width_px));
    Put<std::uint32_t>(d, 88, static_cast<std::uint32_t>(f.intrinsics.height_px));
    const double k[4] = {f.intrinsics.fx_px, f.intrinsics.fy_px, f.intrinsics.cx_px, f.intrinsics.cy_px};
    std::memcpy(d.data() + 92, k, sizeof(k));
    std::copy(payload.begin() + static_cast<std::ptrdiff_t>(begin), payload.begin() + static_cast<std::ptrdiff_t>(end),
              d.begin() + kHeaderBytes);
    out.push_back(std::move(d));
  }
  return out;
}

std::vector<std::uint8_t> EncodeSensorAck(std::uint32_t frame) {
  std::vector<std::uint8_t> d(8);
  std::memcpy(d.data(), "ALSA", 4);
  Put<std::uint32_t>(d, 4, frame);
  return d;
}

std::optional<std::uint32_t> DecodeSensorAck(const std::vector<std::uint8_t>& d) {
  if (d.size() != 8 || std::memcmp(d.data(), "ALSA", 4) != 0) return std::nullopt;
  return Get<std::uint32_t>(d, 4);
}

std::optional<SensorFrame> SensorFrameAssembler::Push(const std::vector<std::uint8_t>& d) {
  if (d.size() < kHeaderBytes || std::memcmp(d.data(), "ALSF", 4) != 0 || Get<std::uint8_t>(d, 4) != kVersion) {
    ++malformed_;
    return std::nullopt;
  }
  const auto kind = Get<std::uint8_t>(d, 5);
  const std::size_t chunks = Get<std::uint16_t>(d, 6), chunk = Get<std::uint16_t>(d, 8);
  const std::uint32_t number = Get<std::uint32_t>(d, 12);
  const std::size_t total = Get<std::uint32_t>(d, 16);
  if ((kind != 1 && kind != 2) || chunks == 0 || chunk >= chunks || total > (64u << 20)) {
    ++malformed_;
    return std::nullopt;
  }
  if (!frame_ || frame_->frame != number) {
    if (frame_ && received_ < chunks_) ++dropped_;
    SensorFrame f;
    f.kind = static_cast<SensorFrame::Kind>(kind);
    f.frame = number;
    f.stamp_s = Get<double>(d, 20);
    double pose[7];
    std::memcpy(pose, d.data() + 28, sizeof(pose));
    f.world_from_sensor = Eigen::Isometry3d::Identity();
    f.world_from_sensor.linear() = Eigen::Quaterniond(pose[3], pose[4], pose[5], pose[6]).normalized().toRotationMatrix();
    f.world_from_sensor.translation() = Eigen::Vector3d(pose[0], pose[1], pose[2]);
    f.intrinsics.width_px = static_cast<int>(Get<std::uint32_t>(d, 84));
    f.intrinsics.height_px = static_cast<int>(Get<std::uint32_t>(d, 88));
    double k[4];
    std::memcpy(k, d.data() + 92, sizeof(k));
    f.intrinsics.fx_px = k[0];
    f.intrinsics.fy_px = k[1];
    f.intrinsics.cx_px = k[2];
    f.intrinsics.cy_px = k[3];
    frame_ = std::move(f);
    payload_.assign(total, 0);
    have_.assign(chunks, false);
    chunks_ = chunks;
    received_ = 0;
  }
  // The slice's place follows from its index; its length is checked.
  const std::size_t slice = SliceBytes(total, chunks);
  const std::size_t begin = chunk * slice;
  const std::size_t length = d.size() - kHeaderBytes;
  if (chunks != chunks_ || begin > total || length != std::min(slice, total - begin)) {
    ++malformed_;
    return std::nullopt;
  }
  if (!have_[chunk]) {
    std::copy(d.begin() + kHeaderBytes, d.end(), payload_.begin() + static_cast<std::ptrdiff_t>(begin));
    have_[chunk] = true;
    ++received_;
  }
  if (received_ < chunks_) return std::nullopt;
  SensorFrame out = std::move(*frame_);
  frame_.reset();
  if (out.kind == SensorFrame::Kind::kDepthMillimetres) {
    out.depth_mm.resize(payload_.size() / 2);
    std::memcpy(out.depth_mm.data(), payload_.data(), out.depth_mm.size() * 2);
  } else {
    out.points.resize(payload_.size() / 12);
    for (std::size_t i = 0; i < out.points.size(); ++i) std::memcpy(out.points[i].data(), payload_.data() + 12 * i, 12);
  }
  return out;
}

}  // namespace aloft::bridge
