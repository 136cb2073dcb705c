// The decoders that take bytes from outside: the first byte picks one, the
// rest is its input.
//   0  a stored point batch (server/store/records.h)
//   1  a stored OctoMap record
//   2  an OctoMap .bt file (LoadOccupancy's loader)
//   3  a tokens file (auth.tokens_file)
//   4  a point-cloud chunk: decode, validate, and the points decoded into a
//      batch (UploadPointCloud's and Navigate's path before the strand)
//   5  a .pcd file, 6 a .ply file, 7 "x y z" text (the clients' readers,
//      which read what vehicles and users bring)
//   8  a stored Teach chunk, 9 a stored trajectory, 10 a stored mission
//      (then validated as the restore path does)
// Every input must end in a status; none may crash or trip a sanitizer.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <string>

#include "clients/cpp/cloud_io.h"
#include "planners/map/occupancy.h"
#include "server/auth.h"
#include "server/convert/points.h"
#include "server/store/records.h"
#include "server/validate.h"

namespace {

using namespace aloft;

// A cloud file's bytes under a name with its extension, for the readers
// that take a path.
void ReadAsFile(const std::string& bytes, const char* extension) {
  char path[] = "/tmp/aloft-fuzz-cloud-XXXXXX";
  const int fd = mkstemp(path);
  if (fd < 0) return;
  close(fd);
  const std::string named = std::string(path) + extension;
  std::rename(path, named.c_str());
  std::ofstream(named, std::ios::binary) << bytes;
  (void)client::ReadPointCloudFile(named);
  std::remove(named.c_str());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::string bytes(reinterpret_cast<const char*>(data + 1), size - 1);
  switch (data[0] % 11) {
    case 0:
      (void)server::DecodePointBatch(bytes);
      break;
    case 1:
      (void)server::DecodeOctomap(bytes);
      break;
    case 2:
      (void)OccupancyMap::FromBinary(bytes);
      break;
    case 3: {
      auto table = server::TokenTable::Parse(bytes);
      if (table.ok()) {
        const std::string bearer = "Bearer " + bytes.substr(0, 16);
        (void)table->Authenticate(&bearer, 0.0);
      }
      break;
    }
    case 4: {
      v1::PointCloudChunk chunk;
      if (!chunk.ParseFromString(bytes) || !server::Validate(chunk, 1).ok()) break;
      const Box bounds{Vec3(-50, -50, -5), Vec3(50, 50, 20)};
      std::vector<Point3f> points;
      convert::PointCounts counts;
      convert::DecodePoints(chunk.xyz_f32(), convert::SensorToWorld(chunk.header()), bounds, &points, &counts);
      (void)convert::BatchOf(chunk.header(), points);
      break;
    }
    case 5:
      ReadAsFile(bytes, ".pcd");
      break;
    case 6:
      ReadAsFile(bytes, ".ply");
      break;
    case 7:
      (void)client::ParseXyzText(bytes);
      break;
    case 8:
      (void)server::DecodeTeach(bytes);
      break;
    case 9:
      (void)server::DecodeTrajectory(bytes);
      break;
    case 10: {
      auto mission = server::DecodeMission(bytes);
      if (!mission.ok()) break;
      server::SessionParams params;
      params.bounds = Box{Vec3(-50, -50, -5), Vec3(50, 50, 20)};
      (void)server::Validate(mission->spec, params);
      break;
    }
  }
  return 0;
}
