#include "clients/bridge/mavlink.h"

#include <algorithm>
#include <cstring>
#include <type_traits>

namespace aloft::bridge::mavlink {
namespace {

constexpr std::uint8_t kMagicV2 = 0xFD;
constexpr std::uint8_t kMagicV1 = 0xFE;
constexpr std::size_t kHeaderV2 = 10;  // magic to message id
constexpr std::size_t kHeaderV1 = 6;
constexpr std::size_t kSignatureBytes = 13;
constexpr std::uint8_t kIncompatSigned = 0x01;

// Little-endian field writer over a payload buffer, in wire order.
class Writer {
 public:
  template <typename T>
  Writer& operator<<(const T& v) {
    static_assert(std::is_arithmetic_v<T>);
    std::uint8_t bytes[sizeof(T)];
    std::memcpy(bytes, &v, sizeof(T));  // the targets are little-endian (x86, ARM)
    out_.insert(out_.end(), bytes, bytes + sizeof(T));
    return *this;
  }
  template <typename T, std::size_t N>
  Writer& operator<<(const std::array<T, N>& a) {
    for (const T& v : a) *this << v;
    return *this;
  }
  std::vector<std::uint8_t> Take() { return std::move(out_); }

 private:
  std::vector<std::uint8_t> out_;
};

// Reader of a payload zero-extended to its full length (MAVLink 2 drops
// trailing zeros; a MAVLink 1 sender omits the extensions).
class Reader {
 public:
  Reader(const std::uint8_t* data, std::size_t size) : data_(data), size_(size) {}
  template <typename T>
  Reader& operator>>(T& v) {
    static_assert(std::is_arithmetic_v<T>);
    std::uint8_t bytes[sizeof(T)] = {};
    for (std::size_t i = 0; i < sizeof(T); ++i) bytes[i] = pos_ + i < size_ ? data_[pos_ + i] : 0;
    std::memcpy(&v, bytes, sizeof(T));
    pos_ += sizeof(T);
    return *this;
  }
  template <typename T, std::size_t N>
  Reader& operator>>(std::array<T, N>& a) {
    for (T& v : a) *this >> v;
    return *this;
  }

 private:
  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
};

// Each message's fields in wire order, for both directions.
template <typename Stream, typename M>
void Fields(Stream& s, M& m);

template <typename Stream>
void Fields(Stream& s, Heartbeat& m) {
  s << m.custom_mode << m.type << m.autopilot << m.base_mode << m.system_status << m.mavlink_version;
}
template <typename Stream>
void Fields(Stream& s, AttitudeQuaternion& m) {
  s << m.time_boot_ms << m.q1 << m.q2 << m.q3 << m.q4 << m.rollspeed << m.pitchspeed << m.yawspeed
    << m.repr_offset_q;
}
template <typename Stream>
void Fields(Stream& s, LocalPositionNed& m) {
  s << m.time_boot_ms << m.x << m.y << m.z << m.vx << m.vy << m.vz;
}
template <typename Stream>
void Fields(Stream& s, CommandLong& m) {
  s << m.param << m.command << m.target_system << m.target_component << m.confirmation;
}
template <typename Stream>
void Fields(Stream& s, CommandAck& m) {
  s << m.command << m.result << m.progress << m.result_param2 << m.target_system << m.target_component;
}
template <typename Stream>
void Fields(Stream& s, SetPositionTargetLocalNed& m) {
  s << m.time_boot_ms << m.x << m.y << m.z << m.vx << m.vy << m.vz << m.afx << m.afy << m.afz << m.yaw
    << m.yaw_rate << m.type_mask << m.target_system << m.target_component << m.coordinate_frame;
}
template <typename Stream>
void Fields(Stream& s, Odometry& m) {
  s << m.time_usec << m.x << m.y << m.z << m.q << m.vx << m.vy << m.vz << m.rollspeed << m.pitchspeed
    << m.yawspeed << m.pose_covariance << m.velocity_covariance << m.frame_id << m.child_frame_id
    << m.reset_counter << m.estimator_type << m.quality;
}

// The reader reads with >>; Fields is written with <<: adapt.
struct ReadAdapter {
  Reader& r;
  template <typename T>
  ReadAdapter& operator<<(T& v) {
    r >> v;
    return *this;
  }
};

template <typename M>
std::optional<Message> Decode(const std::uint8_t* payload, std::size_t size) {
  M m;
  Reader r(payload, size);
  ReadAdapter a{r};
  Fields(a, m);
  return Message(m);
}

std::optional<Message> DecodePayload(std::uint32_t id, const std::uint8_t* payload, std::size_t size) {
  switch (id) {
    case kHeartbeatId: return Decode<Heartbeat>(payload, size);
    case kAttitudeQuaternionId: return Decode<AttitudeQuaternion>(payload, size);
    case kLocalPositionNedId: return Decode<LocalPositionNed>(payload, size);
    case kCommandLongId: return Decode<CommandLong>(payload, size);
    case kCommandAckId: return Decode<CommandAck>(payload, size);
    case kSetPositionTargetLocalNedId: return Decode<SetPositionTargetLocalNed>(payload, size);
    case kOdometryId: return Decode<Odometry>(payload, size);
    default: return std::nullopt;
  }
}

// Full payload length (extensions included) of a known message.
std::size_t PayloadLength(std::uint32_t id) {
  switch (id) {
    case kHeartbeatId: return 9;
    case kAttitudeQuaternionId: return 48;
    case kLocalPositionNedId: return 28;
    case kCommandLongId: return 33;
    case kCommandAckId: return 10;
    case kSetPositionTargetLocalNedId: return 53;
    case kOdometryId: return 233;
    default: return 0;
  }
}

}  // namespace

std::uint32_t MessageId(const Message& message) {
  constexpr std::uint32_t kIds[] = {kHeartbeatId,  kAttitudeQuaternionId,        kLocalPositionNedId, kCommandLongId,
                                    kCommandAckId, kSetPositionTargetLocalNedId, kOdometryId};
  return kIds[message.index()];
}

std::optional<std::uint8_t> CrcExtra(std::uint32_t message_id) {
  // From the message definitions: the low and high bytes of the X.25 CRC of
  // the message name and its non-extension fields' types and names, folded.
  switch (message_id) {
    case kHeartbeatId: return 50;
    case kAttitudeQuaternionId: return 246;
    case kLocalPositionNedId: return 185;
    case kCommandLongId: return 152;
    case kCommandAckId: return 143;
    case kSetPositionTargetLocalNedId: return 143;
    case kOdometryId: return 91;
    default: return std::nullopt;
  }
}

std::uint16_t CrcAccumulate(const std::uint8_t* data, std::size_t size, std::uint16_t crc) {
  for (std::size_t i = 0; i < size; ++i) {
    std::uint8_t tmp = static_cast<std::uint8_t>(data[i] ^ (crc & 0xFF));
    tmp = static_cast<std::uint8_t>(tmp ^ (tmp << 4));
    crc = static_cast<std::uint16_t>((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4));
  }
  return crc;
}

std::vector<std::uint8_t> EncodePayload(const Message& message) {
  Writer w;
  std::visit([&w](auto m) { Fields(w, m); }, message);
  return w.Take();
}

std::vector<std::uint8_t> Encoder::Encode(const Message& message) {
  std::vector<std::uint8_t> payload = EncodePayload(message);
  // MAVLink 2 sends the payload without its trailing zero bytes, keeping at
  // least one.
  while (payload.size() > 1 && payload.back() == 0) payload.pop_back();
  const std::uint32_t id = MessageId(message);
  const std::array<std::uint8_t, kHeaderV2> header = {kMagicV2,
                                                     static_cast<std::uint8_t>(payload.size()),
                                                     0,  // incompatibility flags: unsigned
                                                     0,  // compatibility flags
                                                     sequence_++,
                                                     system_id_,
                                                     component_id_,
                                                     static_cast<std::uint8_t>(id & 0xFF),
                                                     static_cast<std::uint8_t>((id >> 8) & 0xFF),
                                                     static_cast<std::uint8_t>((id >> 16) & 0xFF)};
  std::vector<std::uint8_t> frame;
  frame.reserve(header.size() + payload.size() + 2);
  frame.insert(frame.end(), header.begin(), header.end());
  frame.insert(frame.end(), payload.begin(), payload.end());
  std::uint16_t crc = CrcAccumulate(frame.data() + 1, frame.size() - 1);
  const std::uint8_t extra = *CrcExtra(id);
  crc = CrcAccumulate(&extra, 1, crc);
  frame.push_back(static_cast<std::uint8_t>(crc & 0xFF));
  frame.push_back(static_cast<std::uint8_t>(crc >> 8));
  return frame;
}

std::ptrdiff_t Parser::TryFrame(const std::uint8_t* b, std::size_t n, Frame* out) {
  const bool v2 = b[0] == kMagicV2;
  if (!v2 && b[0] != kMagicV1) return -1;
  const std::size_t header = v2 ? kHeaderV2 : kHeaderV1;
  if (n < header) return 0;
  const std::size_t length = b[1];
  std::uint32_t id = 0;
  std::size_t signature = 0;
  if (v2) {
    const std::uint8_t incompat = b[2];
    if ((incompat & ~kIncompatSigned) != 0) return -1;  // a flag this codec cannot honour
    if (incompat & kIncompatSigned) signature = kSignatureBytes;
    id = static_cast<std::uint32_t>(b[7]) | static_cast<std::uint32_t>(b[8]) << 8 |
         static_cast<std::uint32_t>(b[9]) << 16;
  } else {
    id = b[5];
  }
  const std::optional<std::uint8_t> extra = CrcExtra(id);
  if (!extra) return -1;
  // A payload longer than the message's (a sender with newer extensions)
  // is read up to what this codec knows; MAVLink 1 carries no extensions.
  const std::size_t total = header + length + 2 + signature;
  if (n < total) return 0;
  std::uint16_t crc = CrcAccumulate(b + 1, header - 1 + length);
  crc = CrcAccumulate(&*extra, 1, crc);
  if ((crc & 0xFF) != b[header + length] || (crc >> 8) != b[header + length + 1]) return -1;
  std::optional<Message> message = DecodePayload(id, b + header, std::min(length, PayloadLength(id)));
  if (!message) return -1;
  out->v1 = !v2;
  out->sequence = v2 ? b[4] : b[2];
  out->system_id = v2 ? b[5] : b[3];
  out->component_id = v2 ? b[6] : b[4];
  out->message = *std::move(message);
  return static_cast<std::ptrdiff_t>(total);
}

std::vector<Frame> Parser::Push(const std::uint8_t* data, std::size_t size) {
  buffer_.insert(buffer_.end(), data, data + size);
  std::vector<Frame> frames;
  std::size_t start = 0;
  while (start < buffer_.size()) {
    // Skip to the next magic byte.
    const auto magic = std::find_if(buffer_.begin() + static_cast<std::ptrdiff_t>(start), buffer_.end(),
                                    [](std::uint8_t c) { return c == kMagicV2 || c == kMagicV1; });
    const auto at = static_cast<std::size_t>(magic - buffer_.begin());
    skipped_ += at - start;
    start = at;
    if (start >= buffer_.size()) break;
    Frame frame;
    const std::ptrdiff_t used = TryFrame(buffer_.data() + start, buffer_.size() - start, &frame);
    if (used == 0) break;  // a frame's head: wait for the rest
    if (used < 0) {
      ++skipped_;  // not a frame: resynchronize after this byte
      ++start;
      continue;
    }
    const auto key = static_cast<std::uint16_t>(frame.system_id << 8 | frame.component_id);
    const auto last = last_sequence_.find(key);
    if (last != last_sequence_.end() && static_cast<std::uint8_t>(last->second + 1) != frame.sequence) ++gaps_;
    last_sequence_[key] = frame.sequence;
    ++frames_;
    frames.push_back(std::move(frame));
    start += static_cast<std::size_t>(used);
  }
  buffer_.erase(buffer_.begin(), buffer_.begin() + static_cast<std::ptrdiff_t>(start));
  return frames;
}

}  // namespace aloft::bridge::mavlink
