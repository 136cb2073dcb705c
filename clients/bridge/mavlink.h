// The few MAVLink messages the onboard bridge exchanges with an autopilot
// (PX4 or ArduPilot), written from the published message definitions
// (minimal.xml, common.xml): MAVLink 2 framing with sequence numbers, the
// X.25 CRC seeded with each message's CRC_EXTRA, trailing-zero payload
// truncation, and a stream parser that also reads MAVLink 1 frames.
//
// Wire layout of a MAVLink 2 frame: 0xFD, payload length, incompatibility
// flags, compatibility flags, sequence, system id, component id, message id
// (3 bytes, little-endian), payload, CRC (2 bytes, little-endian) over every
// byte after the magic and then CRC_EXTRA; 13 signature bytes follow when
// incompatibility flag 0x01 is set. A MAVLink 1 frame: 0xFE, length,
// sequence, system id, component id, message id (1 byte), payload, CRC.
// Payload fields are little-endian, sorted by type size (largest first),
// with extension fields after the rest in their declared order.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <unordered_map>
#include <variant>
#include <vector>

namespace aloft::bridge::mavlink {

// Message ids.
constexpr std::uint32_t kHeartbeatId = 0;
constexpr std::uint32_t kAttitudeQuaternionId = 31;
constexpr std::uint32_t kLocalPositionNedId = 32;
constexpr std::uint32_t kCommandLongId = 76;
constexpr std::uint32_t kCommandAckId = 77;
constexpr std::uint32_t kSetPositionTargetLocalNedId = 84;
constexpr std::uint32_t kOdometryId = 331;

// HEARTBEAT (0).
struct Heartbeat {
  std::uint32_t custom_mode = 0;
  std::uint8_t type = 0;       // MAV_TYPE (2: quadrotor, 18: onboard controller)
  std::uint8_t autopilot = 0;  // MAV_AUTOPILOT (8: invalid, i.e. not a flight controller)
  std::uint8_t base_mode = 0;  // MAV_MODE_FLAG bits
  std::uint8_t system_status = 0;
  std::uint8_t mavlink_version = 3;
};

// ATTITUDE_QUATERNION (31): body (FRD) to local NED, w first.
struct AttitudeQuaternion {
  std::uint32_t time_boot_ms = 0;
  float q1 = 1, q2 = 0, q3 = 0, q4 = 0;
  float rollspeed = 0, pitchspeed = 0, yawspeed = 0;  // rad/s, body FRD
  std::array<float, 4> repr_offset_q{};               // extension
};

// LOCAL_POSITION_NED (32).
struct LocalPositionNed {
  std::uint32_t time_boot_ms = 0;
  float x = 0, y = 0, z = 0;     // m, NED
  float vx = 0, vy = 0, vz = 0;  // m/s, NED
};

// COMMAND_LONG (76).
struct CommandLong {
  std::array<float, 7> param{};
  std::uint16_t command = 0;  // MAV_CMD
  std::uint8_t target_system = 0;
  std::uint8_t target_component = 0;
  std::uint8_t confirmation = 0;
};

// COMMAND_ACK (77).
struct CommandAck {
  std::uint16_t command = 0;
  std::uint8_t result = 0;  // MAV_RESULT (0: accepted)
  // Extensions.
  std::uint8_t progress = 0;
  std::int32_t result_param2 = 0;
  std::uint8_t target_system = 0;
  std::uint8_t target_component = 0;
};

// SET_POSITION_TARGET_LOCAL_NED (84).
struct SetPositionTargetLocalNed {
  std::uint32_t time_boot_ms = 0;
  float x = 0, y = 0, z = 0;        // m, NED
  float vx = 0, vy = 0, vz = 0;     // m/s
  float afx = 0, afy = 0, afz = 0;  // m/s^2
  float yaw = 0, yaw_rate = 0;      // rad, rad/s
  std::uint16_t type_mask = 0;      // POSITION_TARGET_TYPEMASK: a set bit ignores the field
  std::uint8_t target_system = 0;
  std::uint8_t target_component = 0;
  std::uint8_t coordinate_frame = 1;  // MAV_FRAME_LOCAL_NED
};

// ODOMETRY (331).
struct Odometry {
  std::uint64_t time_usec = 0;
  float x = 0, y = 0, z = 0;
  std::array<float, 4> q{1, 0, 0, 0};
  float vx = 0, vy = 0, vz = 0;
  float rollspeed = 0, pitchspeed = 0, yawspeed = 0;
  std::array<float, 21> pose_covariance{};
  std::array<float, 21> velocity_covariance{};
  std::uint8_t frame_id = 0;  // MAV_FRAME
  std::uint8_t child_frame_id = 0;
  // Extensions.
  std::uint8_t reset_counter = 0;
  std::uint8_t estimator_type = 0;
  std::int8_t quality = 0;
};

using Message = std::variant<Heartbeat, AttitudeQuaternion, LocalPositionNed, CommandLong, CommandAck,
                             SetPositionTargetLocalNed, Odometry>;

std::uint32_t MessageId(const Message& message);
// CRC_EXTRA of a message this codec knows; nullopt otherwise.
std::optional<std::uint8_t> CrcExtra(std::uint32_t message_id);
// X.25 (CRC-16/MCRF4XX) accumulation, as MAVLink's checksum.
std::uint16_t CrcAccumulate(const std::uint8_t* data, std::size_t size, std::uint16_t crc = 0xFFFF);

// The type mask that flies position, velocity, acceleration and yaw
// (yaw rate ignored).
constexpr std::uint16_t kUsePositionVelocityAccelerationYaw = 0x0800;

// A decoded frame.
struct Frame {
  std::uint8_t sequence = 0;
  std::uint8_t system_id = 0;
  std::uint8_t component_id = 0;
  bool v1 = false;
  Message message;
};

// Encodes MAVLink 2 frames from one system and component, numbering them.
class Encoder {
 public:
  Encoder(std::uint8_t system_id, std::uint8_t component_id) : system_id_(system_id), component_id_(component_id) {}
  std::vector<std::uint8_t> Encode(const Message& message);
  std::uint8_t next_sequence() const { return sequence_; }
  void set_next_sequence(std::uint8_t sequence) { sequence_ = sequence; }

 private:
  std::uint8_t system_id_;
  std::uint8_t component_id_;
  std::uint8_t sequence_ = 0;
};

// The payload of a message, untruncated (the message's full length).
std::vector<std::uint8_t> EncodePayload(const Message& message);

// Reads frames out of a byte stream in arbitrary pieces. Bytes that do not
// form a valid frame of a known message (bad CRC, unknown id, unsupported
// incompatibility flags, garbage) are skipped one at a time, so the parser
// resynchronizes on the next frame; nothing it is given can make it fail.
class Parser {
 public:
  // Appends bytes and returns the frames they complete.
  std::vector<Frame> Push(const std::uint8_t* data, std::size_t size);
  std::vector<Frame> Push(const std::vector<std::uint8_t>& data) { return Push(data.data(), data.size()); }

  std::uint64_t frames() const { return frames_; }
  std::uint64_t bytes_skipped() const { return skipped_; }
  // Frames whose sequence number was not the one after the previous frame's
  // from the same system and component (lost or reordered frames).
  std::uint64_t sequence_gaps() const { return gaps_; }

 private:
  // A frame at b[0]: its length when complete and valid, 0 when more bytes
  // are needed, -1 when b[0] starts none.
  static std::ptrdiff_t TryFrame(const std::uint8_t* b, std::size_t n, Frame* out);

  std::vector<std::uint8_t> buffer_;
  std::unordered_map<std::uint16_t, std::uint8_t> last_sequence_;  // by system id << 8 | component id
  std::uint64_t frames_ = 0, skipped_ = 0, gaps_ = 0;
};

}  // namespace aloft::bridge::mavlink
