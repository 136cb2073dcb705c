#include "clients/cpp/cloud_io.h"

#include <cstring>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace aloft::client {
namespace {

using ::testing::HasSubstr;

std::string LittleEndian(const void* p, std::size_t n) {
  return std::string(static_cast<const char*>(p), n);  // test hosts are little-endian (x86-64)
}

TEST(CloudIoTest, XyzTextWithCommentsAndCommas) {
  const auto pts = ParseXyzText("# header\n1 2 3\n\n4.5,5,6 extra\n  -1\t-2\t-3\n");
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 3u);
  EXPECT_EQ((*pts)[1], Point3f(4.5f, 5, 6));
  EXPECT_EQ((*pts)[2], Point3f(-1, -2, -3));
  EXPECT_THAT(ParseXyzText("1 2\n").status().message(), HasSubstr("line 1 has 2 columns"));
  EXPECT_THAT(ParseXyzText("1 2 x\n").status().message(), HasSubstr("'x' is not a number"));
}

TEST(CloudIoTest, PcdAsciiWithExtraFields) {
  const auto pts = ParsePcd(
      "# .PCD v0.7\nVERSION 0.7\nFIELDS intensity x y z\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
      "WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n9 1 2 3\n9 4 5 6\n");
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 2u);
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
      "POINTS 3\nDATA binary\n";
  const auto pts = ParsePcd(header + body);
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 3u);
  EXPECT_EQ((*pts)[2], Point3f(2, 2.5f, -2));
  EXPECT_THAT(ParsePcd(header + body.substr(0, 20)).status().message(), HasSubstr("truncated"));
  EXPECT_THAT(ParsePcd("FIELDS x y\nPOINTS 1\nDATA ascii\n1 2\n").status().message(),
              HasSubstr("x, y and z"));
  EXPECT_THAT(ParsePcd("FIELDS x y z\nPOINTS 1\nDATA binary_compressed\n").status().message(),
              HasSubstr("not supported"));
}

TEST(CloudIoTest, PlyAsciiAndBinary) {
  auto pts = ParsePly(
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
      "property float z\nproperty uchar red\nelement face 0\nproperty list uchar int vertex_index\n"
      "end_header\n1 2 3 255\n4 5 6 0\n");
  ASSERT_TRUE(pts.ok()) << pts.status();
  EXPECT_EQ((*pts)[0], Point3f(1, 2, 3));

  std::string body;
  const double xyz[3] = {1.25, -2.5, 3.75};
  body += LittleEndian(xyz, 24);
  pts = ParsePly("ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty double x\n"
                 "property double y\nproperty double z\nend_header\n" + body);
  ASSERT_TRUE(pts.ok()) << pts.status();
  EXPECT_EQ((*pts)[0], Point3f(1.25f, -2.5f, 3.75f));
  EXPECT_THAT(ParsePly("ply\nformat binary_big_endian 1.0\nelement vertex 0\nend_header\n").status().message(),
              HasSubstr("not supported"));
  EXPECT_THAT(ParsePly("plx\n").status().message(), HasSubstr("magic"));
}

TEST(CloudIoTest, WritePlyRoundTripsThroughTheFileReader) {
  const std::string path = ::testing::TempDir() + "/cloud_io_test.ply";
  const std::vector<Point3f> points = {{1, 2, 3}, {-4, 5.5f, 0}, {1e3f, -1e-3f, 7}};
  ASSERT_TRUE(WritePly(path, points).ok());
  const auto back = ReadPointCloudFile(path);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, points);
  EXPECT_EQ(ReadPointCloudFile("/nonexistent.pcd").status().code(), absl::StatusCode::kNotFound);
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
