#include "clients/cpp/cloud_io.h"

#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"

namespace aloft::client {

namespace {

// Scalar field of a binary record.
struct Field {
  std::string name;
  char type = 'F';  // F float, I signed, U unsigned
  int size = 4;
  int count = 1;
};

double ReadScalarLE(const char* p, const Field& f) {
  unsigned char b[8] = {};
  std::memcpy(b, p, static_cast<std::size_t>(f.size));
  std::uint64_t u = 0;
  for (int i = f.size - 1; i >= 0; --i) u = (u << 8) | b[i];
  if (f.type == 'F' && f.size == 4) {
    const auto bits = static_cast<std::uint32_t>(u);
    float v;
    std::memcpy(&v, &bits, 4);
    return v;
  }
  if (f.type == 'F' && f.size == 8) {
    double v;
    std::memcpy(&v, &u, 8);
    return v;
  }
  if (f.type == 'U') return static_cast<double>(u);
  const int shift = 64 - 8 * f.size;  // sign-extend
  return static_cast<double>(static_cast<std::int64_t>(u << shift) >> shift);
}

// Reads binary records of `fields` into points; x, y, z must be among them.
absl::StatusOr<std::vector<Point3f>> ReadBinaryRecords(const std::string& bytes, std::size_t offset,
                                                       std::size_t count,
                                                       const std::vector<Field>& fields,
                                                       const char* format) {
  int ix = -1, iy = -1, iz = -1;
  std::size_t record = 0;
  std::vector<std::size_t> at;
  for (std::size_t i = 0; i < fields.size(); ++i) {
    at.push_back(record);
    record += static_cast<std::size_t>(fields[i].size * fields[i].count);
    if (fields[i].name == "x") ix = static_cast<int>(i);
    if (fields[i].name == "y") iy = static_cast<int>(i);
    if (fields[i].name == "z") iz = static_cast<int>(i);
  }
  if (ix < 0 || iy < 0 || iz < 0) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: fields x, y and z are required", format));
  }
  if (bytes.size() < offset + count * record) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: header declares %d points (%d bytes) but only %d bytes follow: file truncated", format,
        count, count * record, bytes.size() - offset));
  }
  std::vector<Point3f> points(count);
  for (std::size_t n = 0; n < count; ++n) {
    const char* r = bytes.data() + offset + n * record;
    points[n] = Point3f(static_cast<float>(ReadScalarLE(r + at[ix], fields[ix])),
                        static_cast<float>(ReadScalarLE(r + at[iy], fields[iy])),
                        static_cast<float>(ReadScalarLE(r + at[iz], fields[iz])));
  }
  return points;
}

// Reads lines of whitespace-separated numbers, taking columns ix, iy, iz.
absl::StatusOr<std::vector<Point3f>> ReadTextRecords(std::istream& in, std::size_t count,
                                                     int ix, int iy, int iz, const char* format) {
  std::vector<Point3f> points;
  std::string line;
  int line_no = 0;
  while ((count == 0 || points.size() < count) && std::getline(in, line)) {
    ++line_no;
    const absl::string_view body = absl::StripAsciiWhitespace(line);
    if (body.empty() || body[0] == '#') continue;
    std::vector<absl::string_view> cols = absl::StrSplit(body, absl::ByAnyChar(" \t,"), absl::SkipEmpty());
    const int need = std::max({ix, iy, iz}) + 1;
    if (static_cast<int>(cols.size()) < need) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: data line %d has %d columns, need %d", format, line_no, cols.size(), need));
    }
    float v[3];
    const int idx[3] = {ix, iy, iz};
    for (int k = 0; k < 3; ++k) {
      if (!absl::SimpleAtof(cols[static_cast<std::size_t>(idx[k])], &v[k])) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "%s: data line %d: '%s' is not a number", format, line_no, cols[static_cast<std::size_t>(idx[k])]));
      }
    }
    points.emplace_back(v[0], v[1], v[2]);
  }
  if (count != 0 && points.size() < count) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: header declares %d points, file has %d: truncated", format, count, points.size()));
  }
  return points;
}

}  // namespace

absl::StatusOr<std::vector<Point3f>> ParseXyzText(const std::string& text) {
  std::istringstream in(text);
  return ReadTextRecords(in, 0, 0, 1, 2, "xyz");
}

absl::StatusOr<std::vector<Point3f>> ParsePcd(const std::string& bytes) {
  std::istringstream in(bytes);
  std::vector<Field> fields;
  std::size_t points = 0;
  std::string line, data;
  while (data.empty() && std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> tok = absl::StrSplit(absl::StripAsciiWhitespace(line), ' ', absl::SkipEmpty());
    if (tok.empty()) continue;
    const std::string& key = tok[0];
    if (key == "FIELDS") {
      fields.clear();
      for (std::size_t i = 1; i < tok.size(); ++i) fields.push_back({tok[i], 'F', 4, 1});
    } else if (key == "SIZE" || key == "TYPE" || key == "COUNT") {
      if (tok.size() != fields.size() + 1) {
        return absl::InvalidArgumentError(absl::StrFormat("pcd: %s has %d entries for %d fields", key, tok.size() - 1, fields.size()));
      }
      for (std::size_t i = 1; i < tok.size(); ++i) {
        int v = 0;
        if (key == "TYPE") {
          fields[i - 1].type = tok[i][0];
        } else if (!absl::SimpleAtoi(tok[i], &v) || v <= 0 || (key == "SIZE" && v > 8)) {
          return absl::InvalidArgumentError(absl::StrFormat("pcd: bad %s entry '%s'", key, tok[i]));
        } else {
          (key == "SIZE" ? fields[i - 1].size : fields[i - 1].count) = v;
        }
      }
    } else if (key == "POINTS" && tok.size() == 2) {
      if (!absl::SimpleAtoi(tok[1], &points)) return absl::InvalidArgumentError("pcd: bad POINTS");
    } else if (key == "DATA" && tok.size() == 2) {
      data = tok[1];
    }
  }
  if (data.empty()) return absl::InvalidArgumentError("pcd: no DATA line");
  if (data == "ascii") {
    int ix = -1, iy = -1, iz = -1, col = 0;
    for (const auto& f : fields) {
      if (f.name == "x") ix = col;
      if (f.name == "y") iy = col;
      if (f.name == "z") iz = col;
      col += f.count;
    }
    if (ix < 0 || iy < 0 || iz < 0) return absl::InvalidArgumentError("pcd: fields x, y and z are required");
    return ReadTextRecords(in, points, ix, iy, iz, "pcd");
  }
  if (data == "binary") {
    const auto offset = static_cast<std::size_t>(in.tellg());
    return ReadBinaryRecords(bytes, offset, points, fields, "pcd");
  }
  return absl::InvalidArgumentError(absl::StrFormat(
      "pcd: DATA %s is not supported (use ascii or binary; binary_compressed is not)", data));
}

absl::StatusOr<std::vector<Point3f>> ParsePly(const std::string& bytes) {
  std::istringstream in(bytes);
  std::string line;
  if (!std::getline(in, line) || absl::StripAsciiWhitespace(line) != "ply") {
    return absl::InvalidArgumentError("ply: missing 'ply' magic line");
  }
  std::string format;
  std::size_t vertices = 0;
  bool in_vertex = false, vertex_seen = false;
  std::vector<Field> fields;
  while (std::getline(in, line)) {
    std::vector<std::string> tok = absl::StrSplit(absl::StripAsciiWhitespace(line), ' ', absl::SkipEmpty());
    if (tok.empty()) continue;
    if (tok[0] == "end_header") break;
    if (tok[0] == "format" && tok.size() >= 2) format = tok[1];
    if (tok[0] == "element" && tok.size() == 3) {
      if (vertex_seen && !in_vertex) continue;
      in_vertex = tok[1] == "vertex";
      if (!in_vertex && !vertex_seen) {
        return absl::InvalidArgumentError("ply: the vertex element must come first");
      }
      if (in_vertex) {
        vertex_seen = true;
        if (!absl::SimpleAtoi(tok[2], &vertices)) return absl::InvalidArgumentError("ply: bad vertex count");
      }
    }
    if (tok[0] == "property" && in_vertex) {
      if (tok.size() != 3) return absl::InvalidArgumentError("ply: list properties on vertices are not supported");
      const std::string& t = tok[1];
      Field f{tok[2], 'F', 4, 1};
      if (t == "float" || t == "float32") f = {tok[2], 'F', 4, 1};
      else if (t == "double" || t == "float64") f = {tok[2], 'F', 8, 1};
      else if (t == "char" || t == "int8") f = {tok[2], 'I', 1, 1};
      else if (t == "uchar" || t == "uint8") f = {tok[2], 'U', 1, 1};
      else if (t == "short" || t == "int16") f = {tok[2], 'I', 2, 1};
      else if (t == "ushort" || t == "uint16") f = {tok[2], 'U', 2, 1};
      else if (t == "int" || t == "int32") f = {tok[2], 'I', 4, 1};
      else if (t == "uint" || t == "uint32") f = {tok[2], 'U', 4, 1};
      else return absl::InvalidArgumentError(absl::StrFormat("ply: unknown property type '%s'", t));
      fields.push_back(f);
    }
  }
  if (!vertex_seen) return absl::InvalidArgumentError("ply: no vertex element");
  if (format == "ascii") {
    int ix = -1, iy = -1, iz = -1;
    for (std::size_t i = 0; i < fields.size(); ++i) {
      if (fields[i].name == "x") ix = static_cast<int>(i);
      if (fields[i].name == "y") iy = static_cast<int>(i);
      if (fields[i].name == "z") iz = static_cast<int>(i);
    }
    if (ix < 0 || iy < 0 || iz < 0) return absl::InvalidArgumentError("ply: properties x, y and z are required");
    return ReadTextRecords(in, vertices, ix, iy, iz, "ply");
  }
  if (format == "binary_little_endian") {
    return ReadBinaryRecords(bytes, static_cast<std::size_t>(in.tellg()), vertices, fields, "ply");
  }
  return absl::InvalidArgumentError(absl::StrFormat(
      "ply: format '%s' is not supported (use ascii or binary_little_endian)", format));
}

absl::StatusOr<std::vector<Point3f>> ReadPointCloudFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrFormat("cannot read '%s'", path));
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string bytes = ss.str();
  absl::StatusOr<std::vector<Point3f>> points;
  if (absl::EndsWithIgnoreCase(path, ".pcd")) {
    points = ParsePcd(bytes);
  } else if (absl::EndsWithIgnoreCase(path, ".ply")) {
    points = ParsePly(bytes);
  } else {
    points = ParseXyzText(bytes);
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
  std::ofstream out(path, std::ios::binary);
  if (!out) return absl::PermissionDeniedError(absl::StrFormat("cannot write '%s'", path));
  out << "ply\nformat binary_little_endian 1.0\nelement vertex " << points.size()
      << "\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  const std::string body = PackXyzF32(points.data(), points.size());
  out.write(body.data(), static_cast<std::streamsize>(body.size()));
  if (!out) return absl::DataLossError(absl::StrFormat("writing '%s' failed", path));
  return absl::OkStatus();
}

}  // namespace aloft::client
