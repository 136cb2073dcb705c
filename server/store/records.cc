#include "server/store/records.h"

#include <cstdint>
#include <cstring>
#include <limits>

#include <zlib.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/convert/convert.h"

namespace aloft::server {

namespace {

// Payload layout (little-endian):
//   u8 version (1) | u8 flags (1: sensor origin, 2: replace) |
//   f64 x3 origin (present when flag 1) | u64 raw size | zlib stream
constexpr std::uint8_t kVersion = 1;
constexpr std::uint8_t kHasOrigin = 1, kReplace = 2;
// Far above any session's quota, below what a corrupt length could ask.
constexpr std::uint64_t kMaxRawBytes = 1ULL << 34;

void PutU64(std::string* out, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
std::uint64_t GetU64(const char* p) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(static_cast<unsigned char>(p[i])) << (8 * i);
  return v;
}
void PutF64(std::string* out, double d) {
  std::uint64_t bits;
  std::memcpy(&bits, &d, sizeof bits);
  PutU64(out, bits);
}
double GetF64(const char* p) {
  const std::uint64_t bits = GetU64(p);
  double d;
  std::memcpy(&d, &bits, sizeof d);
  return d;
}
void PutF32(std::string* out, float f) {
  std::uint32_t bits;
  std::memcpy(&bits, &f, sizeof bits);
  for (int i = 0; i < 4; ++i) out->push_back(static_cast<char>((bits >> (8 * i)) & 0xff));
}
float GetF32(const char* p) {
  std::uint32_t bits = 0;
  for (int i = 0; i < 4; ++i) bits |= static_cast<std::uint32_t>(static_cast<unsigned char>(p[i])) << (8 * i);
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}

void Compress(const std::string& raw, std::string* out) {
  PutU64(out, raw.size());
  uLongf size = compressBound(static_cast<uLong>(raw.size()));
  const std::size_t at = out->size();
  out->resize(at + size);
  // Level 1: points compress little better at higher levels, and the
  // write is on the upload's path.
  compress2(reinterpret_cast<Bytef*>(&(*out)[at]), &size, reinterpret_cast<const Bytef*>(raw.data()),
            static_cast<uLong>(raw.size()), 1);
  out->resize(at + size);
}

absl::StatusOr<std::string> Decompress(const char* p, std::size_t n) {
  if (n < 8) return absl::DataLossError("stored record truncated before its size");
  const std::uint64_t raw_size = GetU64(p);
  // Deflate expands at most 1032:1, so a size beyond that is corrupt, and
  // is refused before anything is allocated for it.
  if (raw_size > kMaxRawBytes || raw_size > 1032 * static_cast<std::uint64_t>(n - 8) + 64) {
    return absl::DataLossError(absl::StrFormat("stored record claims %d bytes from %d", raw_size, n - 8));
  }
  std::string raw(raw_size, '\0');
  uLongf size = static_cast<uLongf>(raw_size);
  const int rc = uncompress(reinterpret_cast<Bytef*>(raw.data()), &size, reinterpret_cast<const Bytef*>(p + 8),
                            static_cast<uLong>(n - 8));
  if (rc != Z_OK || size != raw_size) {
    return absl::DataLossError(absl::StrFormat("stored record does not decompress (zlib %d)", rc));
  }
  return raw;
}

}  // namespace

std::string EncodePointBatch(const std::vector<Point3f>& points, const std::optional<Vec3>& sensor_origin_m,
                             bool replace) {
  std::string out;
  out.push_back(static_cast<char>(kVersion));
  out.push_back(static_cast<char>((sensor_origin_m ? kHasOrigin : 0) | (replace ? kReplace : 0)));
  if (sensor_origin_m) {
    for (int i = 0; i < 3; ++i) PutF64(&out, (*sensor_origin_m)(i));
  }
  std::string raw;
  raw.reserve(12 * points.size());
  for (const Point3f& p : points) {
    for (int i = 0; i < 3; ++i) PutF32(&raw, p(i));
  }
  Compress(raw, &out);
  return out;
}

absl::StatusOr<DecodedBatch> DecodePointBatch(const std::string& payload) {
  if (payload.size() < 2 || static_cast<std::uint8_t>(payload[0]) != kVersion) {
    return absl::DataLossError("stored point batch has no known version");
  }
  const auto flags = static_cast<std::uint8_t>(payload[1]);
  if ((flags & ~(kHasOrigin | kReplace)) != 0) return absl::DataLossError("stored point batch has unknown flags");
  DecodedBatch batch;
  batch.replace = (flags & kReplace) != 0;
  std::size_t at = 2;
  if (flags & kHasOrigin) {
    if (payload.size() < at + 24) return absl::DataLossError("stored point batch truncated in its origin");
    batch.sensor_origin_m = Vec3(GetF64(&payload[at]), GetF64(&payload[at + 8]), GetF64(&payload[at + 16]));
    at += 24;
    if (!batch.sensor_origin_m->allFinite()) return absl::DataLossError("stored point batch has a non-finite origin");
  }
  absl::StatusOr<std::string> raw = Decompress(payload.data() + at, payload.size() - at);
  if (!raw.ok()) return raw.status();
  if (raw->size() % 12 != 0) return absl::DataLossError("stored point batch is not whole float32 triplets");
  batch.points.reserve(raw->size() / 12);
  for (std::size_t i = 0; i < raw->size(); i += 12) {
    const Point3f p(GetF32(&(*raw)[i]), GetF32(&(*raw)[i + 4]), GetF32(&(*raw)[i + 8]));
    if (!p.allFinite()) return absl::DataLossError("stored point batch holds a non-finite point");
    batch.points.push_back(p);
  }
  return batch;
}

std::string EncodeOctomap(const std::string& bt_bytes) {
  std::string out(1, static_cast<char>(kVersion));
  Compress(bt_bytes, &out);
  return out;
}

std::string EncodeTeach(bool first, const std::vector<Vec3>& poses) {
  std::string out;
  out.push_back(static_cast<char>(kVersion));
  out.push_back(first ? 1 : 0);
  PutU64(&out, poses.size());
  for (const Vec3& p : poses) {
    for (int i = 0; i < 3; ++i) PutF64(&out, p(i));
  }
  return out;
}

absl::StatusOr<DecodedTeach> DecodeTeach(const std::string& payload) {
  if (payload.size() < 10 || static_cast<std::uint8_t>(payload[0]) != kVersion ||
      static_cast<std::uint8_t>(payload[1]) > 1) {
    return absl::DataLossError("stored Teach chunk has no known version");
  }
  DecodedTeach out;
  out.first = payload[1] == 1;
  const std::uint64_t n = GetU64(&payload[2]);
  if (n > (payload.size() - 10) / 24 || payload.size() != 10 + 24 * n) {
    return absl::DataLossError("stored Teach chunk's length does not match its poses");
  }
  for (std::uint64_t i = 0; i < n; ++i) {
    const char* p = &payload[10 + 24 * i];
    out.poses.emplace_back(GetF64(p), GetF64(p + 8), GetF64(p + 16));
    if (!out.poses.back().allFinite()) return absl::DataLossError("stored Teach chunk holds a non-finite pose");
  }
  return out;
}

std::string EncodeTrajectory(const PiecewisePolynomial& trajectory) {
  v1::Trajectory proto;
  convert::ToProto(trajectory, &proto);
  return std::string(1, static_cast<char>(kVersion)) + proto.SerializeAsString();
}

absl::StatusOr<PiecewisePolynomial> DecodeTrajectory(const std::string& payload) {
  v1::Trajectory proto;
  if (payload.empty() || static_cast<std::uint8_t>(payload[0]) != kVersion ||
      !proto.ParseFromArray(payload.data() + 1, static_cast<int>(payload.size() - 1))) {
    return absl::DataLossError("stored trajectory does not decode");
  }
  absl::StatusOr<PiecewisePolynomial> t = convert::FromProto(proto);
  if (!t.ok()) return absl::DataLossError(absl::StrCat("stored trajectory is invalid: ", t.status().message()));
  return t;
}

std::string EncodeMission(MissionSource source, const v1::PlanTrajectoryRequest& spec) {
  std::string out = {static_cast<char>(kVersion), static_cast<char>(source)};
  return out + spec.SerializeAsString();
}

absl::StatusOr<DecodedMission> DecodeMission(const std::string& payload) {
  DecodedMission out;
  if (payload.size() < 2 || static_cast<std::uint8_t>(payload[0]) != kVersion ||
      (payload[1] != static_cast<char>(MissionSource::kPlanTrajectory) &&
       payload[1] != static_cast<char>(MissionSource::kNavigate)) ||
      !out.spec.ParseFromArray(payload.data() + 2, static_cast<int>(payload.size() - 2))) {
    return absl::DataLossError("stored mission does not decode");
  }
  out.source = static_cast<MissionSource>(payload[1]);
  return out;
}

absl::StatusOr<std::string> DecodeOctomap(const std::string& payload) {
  if (payload.empty() || static_cast<std::uint8_t>(payload[0]) != kVersion) {
    return absl::DataLossError("stored OctoMap has no known version");
  }
  return Decompress(payload.data() + 1, payload.size() - 1);
}

}  // namespace aloft::server
