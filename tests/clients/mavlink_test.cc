#include "clients/bridge/mavlink.h"

#include <cmath>
#include <cstring>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "clients/bridge/frames.h"
#include "tests/clients/mavlink_random.h"

namespace aloft::bridge::mavlink {
namespace {

// CRC_EXTRA as the MAVLink generator derives it from a message definition:
// the X.25 CRC of "NAME " and, for each non-extension field in wire order
// (sorted by type size, stable), "type name " (and the array length as a
// byte), folded to one byte. An independent check of the codec's table.
std::uint8_t CrcExtraFromDefinition(const std::string& name,
                                    const std::vector<std::tuple<std::string, std::string, int>>& fields) {
  std::string s = name + " ";
  std::vector<std::tuple<std::string, std::string, int>> sorted = fields;
  auto size = [](const std::string& type) {
    if (type == "uint64_t" || type == "int64_t" || type == "double") return 8;
    if (type == "uint32_t" || type == "int32_t" || type == "float") return 4;
    if (type == "uint16_t" || type == "int16_t") return 2;
    return 1;
  };
  std::stable_sort(sorted.begin(), sorted.end(),
                   [&](const auto& a, const auto& b) { return size(std::get<0>(a)) > size(std::get<0>(b)); });
  for (const auto& [type, field, n] : sorted) {
    s += type + " " + field + " ";
    if (n > 1) s += static_cast<char>(n);
  }
  const std::uint16_t crc = CrcAccumulate(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
  return static_cast<std::uint8_t>((crc & 0xFF) ^ (crc >> 8));
}

TEST(MavlinkTest, CrcIsX25AndCrcExtrasFollowTheDefinitions) {
  const std::string check = "123456789";
  EXPECT_EQ(CrcAccumulate(reinterpret_cast<const std::uint8_t*>(check.data()), check.size()), 0x6F91);
  // Field lists as declared in minimal.xml / common.xml (extensions left out).
  EXPECT_EQ(*CrcExtra(kHeartbeatId),
            CrcExtraFromDefinition("HEARTBEAT", {{"uint8_t", "type", 1}, {"uint8_t", "autopilot", 1},
                                                 {"uint8_t", "base_mode", 1}, {"uint32_t", "custom_mode", 1},
                                                 {"uint8_t", "system_status", 1},
                                                 {"uint8_t", "mavlink_version", 1}}));
  EXPECT_EQ(*CrcExtra(kAttitudeQuaternionId),
            CrcExtraFromDefinition("ATTITUDE_QUATERNION",
                                   {{"uint32_t", "time_boot_ms", 1}, {"float", "q1", 1}, {"float", "q2", 1},
                                    {"float", "q3", 1}, {"float", "q4", 1}, {"float", "rollspeed", 1},
                                    {"float", "pitchspeed", 1}, {"float", "yawspeed", 1}}));
  EXPECT_EQ(*CrcExtra(kLocalPositionNedId),
            CrcExtraFromDefinition("LOCAL_POSITION_NED",
                                   {{"uint32_t", "time_boot_ms", 1}, {"float", "x", 1}, {"float", "y", 1},
                                    {"float", "z", 1}, {"float", "vx", 1}, {"float", "vy", 1}, {"float", "vz", 1}}));
  EXPECT_EQ(*CrcExtra(kCommandLongId),
            CrcExtraFromDefinition("COMMAND_LONG",
                                   {{"uint8_t", "target_system", 1}, {"uint8_t", "target_component", 1},
                                    {"uint16_t", "command", 1}, {"uint8_t", "confirmation", 1},
                                    {"float", "param1", 1}, {"float", "param2", 1}, {"float", "param3", 1},
                                    {"float", "param4", 1}, {"float", "param5", 1}, {"float", "param6", 1},
                                    {"float", "param7", 1}}));
  EXPECT_EQ(*CrcExtra(kCommandAckId),
            CrcExtraFromDefinition("COMMAND_ACK", {{"uint16_t", "command", 1}, {"uint8_t", "result", 1}}));
  EXPECT_EQ(*CrcExtra(kSetPositionTargetLocalNedId),
            CrcExtraFromDefinition(
                "SET_POSITION_TARGET_LOCAL_NED",
                {{"uint32_t", "time_boot_ms", 1}, {"uint8_t", "target_system", 1}, {"uint8_t", "target_component", 1},
                 {"uint8_t", "coordinate_frame", 1}, {"uint16_t", "type_mask", 1}, {"float", "x", 1},
                 {"float", "y", 1}, {"float", "z", 1}, {"float", "vx", 1}, {"float", "vy", 1}, {"float", "vz", 1},
                 {"float", "afx", 1}, {"float", "afy", 1}, {"float", "afz", 1}, {"float", "yaw", 1},
                 {"float", "yaw_rate", 1}}));
  EXPECT_EQ(*CrcExtra(kOdometryId),
            CrcExtraFromDefinition(
                "ODOMETRY", {{"uint64_t", "time_usec", 1}, {"uint8_t", "frame_id", 1}, {"uint8_t", "child_frame_id", 1},
                             {"float", "x", 1}, {"float", "y", 1}, {"float", "z", 1}, {"float", "q", 4},
                             {"float", "vx", 1}, {"float", "vy", 1}, {"float", "vz", 1}, {"float", "rollspeed", 1},
                             {"float", "pitchspeed", 1}, {"float", "yawspeed", 1},
                             {"float", "pose_covariance", 21}, {"float", "velocity_covariance", 21}}));
  EXPECT_FALSE(CrcExtra(1).has_value());
}

TEST(MavlinkTest, FramesRoundTripEveryFieldOfEveryMessage) {
  std::mt19937 g(7);
  const std::vector<Message> messages = RandomMessages(g, 1000);
  Encoder encoder(1, 191);
  Parser parser;
  std::vector<std::uint8_t> stream;
  for (const Message& m : messages) {
    const std::vector<std::uint8_t> frame = encoder.Encode(m);
    ASSERT_EQ(frame[0], 0xFD);
    // Trailing zeros are not sent; the full payload's length bounds it.
    ASSERT_LE(frame.size(), 12 + EncodePayload(m).size());
    stream.insert(stream.end(), frame.begin(), frame.end());
  }
  const std::vector<Frame> frames = parser.Push(stream);
  ASSERT_EQ(frames.size(), messages.size());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    ASSERT_EQ(frames[i].message.index(), messages[i].index()) << i;
    ASSERT_EQ(EncodePayload(frames[i].message), EncodePayload(messages[i])) << i;
    EXPECT_EQ(frames[i].sequence, static_cast<std::uint8_t>(i));
    EXPECT_EQ(frames[i].system_id, 1);
    EXPECT_EQ(frames[i].component_id, 191);
    EXPECT_FALSE(frames[i].v1);
  }
  EXPECT_EQ(parser.sequence_gaps(), 0u);
  EXPECT_EQ(parser.bytes_skipped(), 0u);
}

TEST(MavlinkTest, AHeartbeatOfZerosKeepsOneByteAndTheMavlinkVersion) {
  Encoder encoder(255, 0);
  Heartbeat h;
  h.mavlink_version = 0;
  std::vector<std::uint8_t> frame = encoder.Encode(h);
  EXPECT_EQ(frame[1], 1u);  // all-zero payload: one byte kept
  EXPECT_EQ(frame.size(), 10u + 1u + 2u);
  h.mavlink_version = 3;
  frame = encoder.Encode(h);
  EXPECT_EQ(frame[1], 9u);  // the version is the last byte
  EXPECT_EQ(frame[4], 1u);  // second frame: sequence 1
}

// Builds a MAVLink 1 frame of a message (no extensions, no truncation).
std::vector<std::uint8_t> V1Frame(const Message& m, std::uint8_t seq, std::size_t base_length) {
  std::vector<std::uint8_t> payload = EncodePayload(m);
  payload.resize(base_length);
  std::vector<std::uint8_t> f = {0xFE, static_cast<std::uint8_t>(payload.size()), seq, 7, 1,
                                 static_cast<std::uint8_t>(MessageId(m))};
  f.insert(f.end(), payload.begin(), payload.end());
  std::uint16_t crc = CrcAccumulate(f.data() + 1, f.size() - 1);
  const std::uint8_t extra = *CrcExtra(MessageId(m));
  crc = CrcAccumulate(&extra, 1, crc);
  f.push_back(static_cast<std::uint8_t>(crc & 0xFF));
  f.push_back(static_cast<std::uint8_t>(crc >> 8));
  return f;
}

TEST(MavlinkTest, TheParserSurvivesGarbageTruncationCorruptionAndV1Frames) {
  std::mt19937 g(11);
  const std::vector<Message> messages = RandomMessages(g, 200);
  Encoder encoder(1, 1);
  std::uniform_int_distribution<int> byte(0, 255), kind(0, 9), chunk(1, 97);
  std::vector<std::uint8_t> stream;
  std::vector<std::size_t> expected;  // indices of the messages that must come out
  std::size_t v1_frames = 0, corrupted = 0;
  for (std::size_t i = 0; i < messages.size(); ++i) {
    std::vector<std::uint8_t> frame = encoder.Encode(messages[i]);
    const int k = kind(g);
    if (k == 0) {
      // Garbage before the frame, magic bytes included.
      for (int j = byte(g) % 40; j > 0; --j) stream.push_back(j % 7 == 0 ? 0xFD : static_cast<std::uint8_t>(byte(g)));
    } else if (k == 1) {
      frame[10 + static_cast<std::size_t>(byte(g)) % (frame.size() - 12)] ^= 0x5A;  // corrupted payload: dropped
      ++corrupted;
      stream.insert(stream.end(), frame.begin(), frame.end());
      continue;
    } else if (k == 2) {
      frame.resize(frame.size() / 2);  // truncated: dropped
      stream.insert(stream.end(), frame.begin(), frame.end());
      continue;
    } else if (k == 3 && messages[i].index() == 2) {
      frame = V1Frame(messages[i], 9, 28);  // LOCAL_POSITION_NED as MAVLink 1
      ++v1_frames;
    }
    stream.insert(stream.end(), frame.begin(), frame.end());
    expected.push_back(i);
  }
  for (int j = 0; j < 1000; ++j) stream.push_back(static_cast<std::uint8_t>(byte(g)));
  Parser parser;
  std::vector<Frame> frames;
  for (std::size_t at = 0; at < stream.size();) {
    const std::size_t n = std::min(stream.size() - at, static_cast<std::size_t>(chunk(g)));
    for (Frame& f : parser.Push(stream.data() + at, n)) frames.push_back(std::move(f));
    at += n;
  }
  // A truncated frame swallows the head of the next one only if that head
  // is what its claimed length reaches: those next frames are lost too,
  // and nothing else. Every frame that came out is one that went in.
  std::size_t matched = 0, j = 0;
  std::size_t v1_seen = 0;
  for (const Frame& f : frames) {
    while (j < expected.size() && EncodePayload(messages[expected[j]]) != EncodePayload(f.message)) ++j;
    ASSERT_LT(j, expected.size()) << "a frame came out that was never sent";
    ++matched;
    v1_seen += f.v1;
    ++j;
  }
  EXPECT_GE(matched, expected.size() * 9 / 10) << matched << " of " << expected.size();
  EXPECT_GT(v1_seen, 0u);
  EXPECT_GT(corrupted, 0u);
  EXPECT_GT(v1_frames, 0u);
  EXPECT_GT(parser.bytes_skipped(), 1000u);
  // Pure noise never yields a frame (the CRC) and never fails.
  Parser noise;
  std::size_t noise_frames = 0;
  for (int round = 0; round < 200; ++round) {
    std::vector<std::uint8_t> junk(512);
    for (auto& c : junk) c = static_cast<std::uint8_t>(byte(g));
    noise_frames += noise.Push(junk).size();
  }
  EXPECT_EQ(noise_frames, 0u);
}

TEST(MavlinkTest, SignedFramesAreReadAndUnknownFlagsRefused) {
  Encoder encoder(3, 4);
  LocalPositionNed l;
  l.x = 1.5f;
  std::vector<std::uint8_t> frame = encoder.Encode(l);
  // Mark it signed: the CRC covers the flags, so recompute it, then append
  // a 13-byte signature (not verified by this codec).
  frame[2] = 0x01;
  frame.resize(frame.size() - 2);
  std::uint16_t crc = CrcAccumulate(frame.data() + 1, frame.size() - 1);
  const std::uint8_t extra = *CrcExtra(kLocalPositionNedId);
  crc = CrcAccumulate(&extra, 1, crc);
  frame.push_back(static_cast<std::uint8_t>(crc & 0xFF));
  frame.push_back(static_cast<std::uint8_t>(crc >> 8));
  frame.insert(frame.end(), 13, 0xAB);
  std::vector<std::uint8_t> unsupported = frame;
  unsupported[2] = 0x02;
  Parser parser;
  EXPECT_TRUE(parser.Push(unsupported).empty());
  const std::vector<Frame> frames = parser.Push(frame);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_FLOAT_EQ(std::get<LocalPositionNed>(frames[0].message).x, 1.5f);
}

TEST(MavlinkTest, SequenceGapsAreCounted) {
  Encoder encoder(1, 1);
  Parser parser;
  const Heartbeat h;
  parser.Push(encoder.Encode(h));
  encoder.Encode(h);  // lost
  parser.Push(encoder.Encode(h));
  parser.Push(encoder.Encode(h));
  EXPECT_EQ(parser.frames(), 3u);
  EXPECT_EQ(parser.sequence_gaps(), 1u);
}

TEST(FramesTest, EnuAndNedAgreeOnVectorsYawAndAttitude) {
  // A setpoint 1 m east, 2 m north, 3 m up, heading north.
  const Eigen::Vector3d ned = EnuToNed({1, 2, 3});
  EXPECT_EQ(ned, Eigen::Vector3d(2, 1, -3));
  EXPECT_EQ(NedToEnu(ned), Eigen::Vector3d(1, 2, 3));
  EXPECT_NEAR(EnuYawToNed(0.5 * M_PI), 0.0, 1e-15);  // facing north
  EXPECT_NEAR(EnuYawToNed(0.0), 0.5 * M_PI, 1e-15);  // facing east
  EXPECT_NEAR(NedYawToEnu(EnuYawToNed(0.3)), 0.3, 1e-15);
  // A vehicle level, facing east: in ENU/FLU the identity; in NED/FRD a yaw
  // of +90 degrees.
  const Eigen::Quaterniond q = EnuFluToNedFrd(Eigen::Quaterniond::Identity());
  const Eigen::Quaterniond yaw90(Eigen::AngleAxisd(0.5 * M_PI, Eigen::Vector3d::UnitZ()));
  EXPECT_NEAR(std::abs(q.dot(yaw90)), 1.0, 1e-12);
  std::mt19937 g(3);
  std::normal_distribution<double> n;
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Quaterniond r = Eigen::Quaterniond(n(g), n(g), n(g), n(g)).normalized();
    EXPECT_NEAR(std::abs(NedFrdToEnuFlu(EnuFluToNedFrd(r)).dot(r)), 1.0, 1e-12);
    // The body's forward axis maps like a vector; its right axis is -left.
    const Eigen::Vector3d forward_enu = r * Eigen::Vector3d::UnitX();
    const Eigen::Quaterniond ned_q = EnuFluToNedFrd(r);
    EXPECT_TRUE((ned_q * Eigen::Vector3d::UnitX()).isApprox(EnuToNed(forward_enu), 1e-12));
    EXPECT_TRUE((ned_q * Eigen::Vector3d::UnitY()).isApprox(EnuToNed(-(r * Eigen::Vector3d::UnitY())), 1e-12));
  }
}

}  // namespace
}  // namespace aloft::bridge::mavlink
