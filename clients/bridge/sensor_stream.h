// The simulator's sensor stream to the bridge over UDP: what a camera or
// LiDAR driver would hand the bridge in-process, carried between two
// processes. A frame (a 16-bit millimetre depth image with its intrinsics,
// or float32 points, with the sensor's pose and stamp) is split into
// datagrams of at most max_datagram bytes; the receiver reassembles it and
// drops a frame that is incomplete when a newer one starts. In lockstep
// the receiver acknowledges each frame once the bridge has handled it.
//
// Datagram: a 124-byte little-endian header
//   "ALSF", version (1), kind (1 depth mm, 2 points), chunk count, chunk
//   index, 2 reserved, frame number, payload bytes in all, stamp (f64),
//   pose t x y z, q w x y z (7 f64), width, height (u32), fx fy cx cy (f64)
// and then the chunk's slice of the payload. An acknowledgement is "ALSA"
// and the frame number.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Geometry>

#include "clients/bridge/sensors.h"

namespace aloft::bridge {

struct SensorFrame {
  enum class Kind : std::uint8_t { kDepthMillimetres = 1, kPoints = 2 };
  Kind kind = Kind::kDepthMillimetres;
  std::uint32_t frame = 0;
  double stamp_s = 0.0;
  Eigen::Isometry3d world_from_sensor = Eigen::Isometry3d::Identity();
  PinholeIntrinsics intrinsics;        // depth
  std::vector<std::uint16_t> depth_mm;  // depth, row-major, 0 = no return
  std::vector<Point3f> points;          // points, sensor frame
};

// Rounds a metric depth image to millimetres (0 beyond 65.535 m or for no
// return), as a 16-bit depth camera delivers it.
std::vector<std::uint16_t> ToMillimetres(const DepthImage& image);

std::vector<std::vector<std::uint8_t>> EncodeSensorFrame(const SensorFrame& frame, std::size_t max_datagram = 60000);
std::vector<std::uint8_t> EncodeSensorAck(std::uint32_t frame);
std::optional<std::uint32_t> DecodeSensorAck(const std::vector<std::uint8_t>& datagram);

class SensorFrameAssembler {
 public:
  // A datagram in; the frame it completes, if any. Malformed datagrams are
  // counted and ignored.
  std::optional<SensorFrame> Push(const std::vector<std::uint8_t>& datagram);
  std::uint64_t malformed() const { return malformed_; }
  std::uint64_t frames_dropped() const { return dropped_; }

 private:
  std::optional<SensorFrame> frame_;
  std::vector<std::uint8_t> payload_;
  std::vector<bool> have_;
  std::size_t chunks_ = 0, received_ = 0;
  std::uint64_t malformed_ = 0, dropped_ = 0;
};

}  // namespace aloft::bridge
