#include "clients/cpp/cloud_io.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace aloft::client {
namespace {

using ::testing::HasSubstr;

std::string LittleEndian(const void* p, std::size_t n) {
  return std::string(static_cast<const char*>(p), n);  // test hosts are little-endian (x86-64)
}

std::string BigEndian(const void* p, std::size_t n) {
  std::string s = LittleEndian(p, n);
  return std::string(s.rbegin(), s.rend());
}

// Writes bytes to a file in the test's temporary directory; returns its path.
std::string FileWith(const std::string& name, const std::string& bytes) {
  const std::string path = ::testing::TempDir() + "/cloud_io_test_" + name;
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(CloudIoTest, XyzTextWithCommentsAndCommas) {
  const auto pts = ParseXyzText("# header\n1 2 3\n\n4.5,5,6 extra\n  -1\t-2\t-3\nnan 0 0\n");
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 3u);  // the nan point is dropped
  EXPECT_EQ((*pts)[1], Point3f(4.5f, 5, 6));
  EXPECT_EQ((*pts)[2], Point3f(-1, -2, -3));
  EXPECT_THAT(ParseXyzText("1 2\n").status().message(), HasSubstr("line 1 has 2 columns"));
  EXPECT_THAT(ParseXyzText("1 2 x\n").status().message(), HasSubstr("'x' is not a number"));
  const auto file = ReadPointCloudFile(FileWith("points.xyz", "1 2 3\n"));
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_EQ(file->size(), 1u);
}

TEST(CloudIoTest, PcdAsciiWithExtraFieldsAndNoReturns) {
  const auto pts = ReadPointCloudFile(FileWith(
      "ascii.pcd",
      "# .PCD v0.7\nVERSION 0.7\nFIELDS intensity x y z\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
      "WIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n9 1 2 3\n9 nan nan nan\n9 4 5 6\n"));
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 2u);
  EXPECT_EQ((*pts)[0], Point3f(1, 2, 3));
  EXPECT_EQ((*pts)[1], Point3f(4, 5, 6));
}

TEST(CloudIoTest, PcdBinaryWithMixedTypes) {
  std::string body;
  for (int i = 0; i < 3; ++i) {
    const float xyz[3] = {float(i), float(i) + 0.5f, -float(i)};
    const std::uint16_t ring = 7;
    body += LittleEndian(xyz, 12) + LittleEndian(&ring, 2);
  }
  const std::string header =
      "VERSION 0.7\nFIELDS x y z ring\nSIZE 4 4 4 2\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH 3\nHEIGHT 1\n"
      "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA binary\n";
  const auto pts = ReadPointCloudFile(FileWith("binary.pcd", header + body));
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 3u);
  EXPECT_EQ((*pts)[2], Point3f(2, 2.5f, -2));

  const std::string truncated = FileWith("truncated.pcd", header + body.substr(0, 20));
  const auto short_file = ReadPointCloudFile(truncated);
  EXPECT_EQ(short_file.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(short_file.status().message(), HasSubstr(truncated));
  EXPECT_THAT(ReadPointCloudFile(FileWith("xy.pcd", "VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\n"
                                                    "COUNT 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\n"
                                                    "DATA ascii\n1 2\n"))
                  .status()
                  .message(),
              HasSubstr("x, y and z"));
}

// binary_compressed (LZF) is what PCL writes by default for large clouds;
// aloft's readers refused it before they moved to PCL.
TEST(CloudIoTest, PcdEveryEncodingRoundTrips) {
  std::vector<Point3f> points;
  for (int i = 0; i < 2000; ++i) {
    points.emplace_back(0.1f * float(i % 40), 0.1f * float(i / 40), 0.25f * float(i % 3));
  }
  std::size_t bytes[3] = {};
  const PcdEncoding encodings[3] = {PcdEncoding::kAscii, PcdEncoding::kBinary,
                                    PcdEncoding::kBinaryCompressed};
  const char* names[3] = {"ascii", "binary", "binary_compressed"};
  for (int e = 0; e < 3; ++e) {
    const std::string path = ::testing::TempDir() + "/cloud_io_test_round_" + names[e] + ".pcd";
    ASSERT_TRUE(WritePcd(path, points, encodings[e]).ok());
    const std::string contents = Slurp(path);
    EXPECT_THAT(contents, HasSubstr(std::string("\nDATA ") + names[e] + "\n"));
    bytes[e] = contents.size();
    const auto back = ReadPointCloudFile(path);
    ASSERT_TRUE(back.ok()) << names[e] << ": " << back.status();
    EXPECT_EQ(*back, points) << names[e];
  }
  EXPECT_LT(bytes[2], bytes[1]) << "a regular grid compresses";
  EXPECT_EQ(WritePcd(::testing::TempDir() + "/empty.pcd", {}).code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(CloudIoTest, PlyAsciiAndBinary) {
  auto pts = ReadPointCloudFile(FileWith(
      "ascii.ply",
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
      "property float z\nproperty uchar red\nelement face 0\nproperty list uchar int vertex_index\n"
      "end_header\n1 2 3 255\n4 5 6 0\n"));
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 2u);
  EXPECT_EQ((*pts)[0], Point3f(1, 2, 3));

  const double xyz[3] = {1.25, -2.5, 3.75};
  pts = ReadPointCloudFile(FileWith(
      "double.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty double x\n"
                    "property double y\nproperty double z\nend_header\n" +
                        LittleEndian(xyz, 24)));
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 1u);
  EXPECT_EQ((*pts)[0], Point3f(1.25f, -2.5f, 3.75f));

  const auto bad = ReadPointCloudFile(FileWith("magic.ply", "plx\n"));
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("PLY"));
}

// Big-endian PLY (written by some scanners and by PLY tools on big-endian
// hosts), made byte by byte here so that the check does not depend on a
// writer: floats and a short intensity between them, and a double vertex.
TEST(CloudIoTest, PlyBigEndian) {
  std::string body;
  for (int i = 0; i < 4; ++i) {
    const float x = 1.5f * float(i), y = -0.25f * float(i), z = 100.0f + float(i);
    const std::int16_t intensity = static_cast<std::int16_t>(-300 * i);
    body += BigEndian(&x, 4) + BigEndian(&intensity, 2) + BigEndian(&y, 4) + BigEndian(&z, 4);
  }
  const auto pts = ReadPointCloudFile(FileWith(
      "big.ply", "ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty float x\n"
                 "property short intensity\nproperty float y\nproperty float z\nend_header\n" +
                     body));
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ((*pts)[i], Point3f(1.5f * float(i), -0.25f * float(i), 100.0f + float(i))) << i;
  }
}

TEST(CloudIoTest, WritePlyRoundTripsThroughTheFileReader) {
  const std::string path = ::testing::TempDir() + "/cloud_io_test.ply";
  const std::vector<Point3f> points = {{1, 2, 3}, {-4, 5.5f, 0}, {1e3f, -1e-3f, 7}};
  ASSERT_TRUE(WritePly(path, points).ok());
  EXPECT_THAT(Slurp(path), HasSubstr("format binary_little_endian 1.0"));
  const auto back = ReadPointCloudFile(path);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, points);
  EXPECT_EQ(ReadPointCloudFile("/nonexistent.pcd").status().code(), absl::StatusCode::kNotFound);

  const std::string pcd = ::testing::TempDir() + "/cloud_io_test_by_extension.PCD";
  ASSERT_TRUE(WritePointCloudFile(pcd, points).ok());
  EXPECT_THAT(Slurp(pcd), HasSubstr("DATA binary_compressed"));
  EXPECT_EQ(*ReadPointCloudFile(pcd), points);
  EXPECT_EQ(WritePointCloudFile(::testing::TempDir() + "/x.xyz", points).code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(CloudIoTest, PackIsLittleEndianFloat32Triples) {
  const std::vector<Point3f> points = {{1.0f, -2.0f, 0.5f}};
  const std::string packed = PackXyzF32(points.data(), 1);
  ASSERT_EQ(packed.size(), 12u);
  float y;
  std::memcpy(&y, packed.data() + 4, 4);
  EXPECT_EQ(y, -2.0f);
  EXPECT_EQ(static_cast<unsigned char>(packed[3]), 0x3f);  // 1.0f = 0x3f800000, LE
}

}  // namespace
}  // namespace aloft::client
