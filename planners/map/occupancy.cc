#include "planners/map/occupancy.h"

#include <cmath>
#include <cstdlib>
#include <sstream>
#include <utility>

#include <octomap/OcTree.h>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"

namespace aloft {

namespace {

double Probability(float log_odds) { return 1.0 / (1.0 + std::exp(-static_cast<double>(log_odds))); }

}  // namespace

struct OccupancyMap::Impl {
  explicit Impl(double resolution_m) : tree(resolution_m) {}
  octomap::OcTree tree;
};

OccupancyMap::OccupancyMap(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
OccupancyMap::OccupancyMap(OccupancyMap&&) noexcept = default;
OccupancyMap& OccupancyMap::operator=(OccupancyMap&&) noexcept = default;
OccupancyMap::~OccupancyMap() = default;

absl::StatusOr<OccupancyMap> OccupancyMap::Create(double resolution_m, const OccupancyModel& model) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("resolution_m", resolution_m));
  if (resolution_m < 1e-3 || resolution_m > 100.0) {
    return absl::InvalidArgumentError(absl::StrFormat("resolution_m must be in [0.001, 100], got %g", resolution_m));
  }
  if (!(model.hit_log_odds > 0.0f) || !(model.miss_log_odds < 0.0f) ||
      !(model.min_log_odds < model.occupied_above_log_odds) || !(model.occupied_above_log_odds < model.max_log_odds)) {
    return absl::InvalidArgumentError(
        "occupancy model needs hit > 0 > miss and min < occupied threshold < max log-odds");
  }
  auto impl = std::make_unique<Impl>(resolution_m);
  octomap::OcTree& t = impl->tree;
  t.setProbHit(Probability(model.hit_log_odds));
  t.setProbMiss(Probability(model.miss_log_odds));
  t.setClampingThresMin(Probability(model.min_log_odds));
  t.setClampingThresMax(Probability(model.max_log_odds));
  t.setOccupancyThres(Probability(model.occupied_above_log_odds));
  return OccupancyMap(std::move(impl));
}

namespace {

// One node of a binary tree's data as OctoMap's reader walks it: two bytes
// of child states (2 bits a child: 01 free, 10 occupied, 11 inner), then
// the inner children in order. False when the data ends first or an inner
// node lies deeper than the tree's 16 levels.
bool WalkBinaryNode(const std::string& bytes, std::size_t* at, int depth) {
  constexpr int kTreeDepth = 16;
  if (depth >= kTreeDepth || *at + 2 > bytes.size()) return false;
  const unsigned char states[2] = {static_cast<unsigned char>(bytes[*at]), static_cast<unsigned char>(bytes[*at + 1])};
  *at += 2;
  for (const unsigned char s : states) {
    for (int i = 0; i < 4; ++i) {
      if (((s >> (2 * i)) & 3) == 3 && !WalkBinaryNode(bytes, at, depth + 1)) return false;
    }
  }
  return true;
}

}  // namespace

absl::StatusOr<OccupancyMap> OccupancyMap::FromBinary(const std::string& bt_bytes) {
  if (bt_bytes.empty()) return absl::InvalidArgumentError("the OctoMap .bt data is empty");
  // A binary tree file starts with this line; checking it first keeps text
  // files and other data away from the parser.
  constexpr char kHeader[] = "# Octomap OcTree binary file";
  if (bt_bytes.compare(0, sizeof(kHeader) - 1, kHeader) != 0) {
    return absl::InvalidArgumentError(
        "not an OctoMap binary tree: the data does not start with '# Octomap OcTree binary file'");
  }
  // OctoMap reads a tree of another type into an OcTree with only a warning.
  const std::size_t id_at = bt_bytes.find("\nid ");
  if (id_at == std::string::npos || bt_bytes.compare(id_at, 11, "\nid OcTree\n") != 0) {
    return absl::InvalidArgumentError("not an OctoMap OcTree: the header's id line is missing or names another tree type");
  }
  // OctoMap's reader trusts the node states: it recurses without a depth
  // limit and reads on past the end of the data (decoder_fuzz: 407 bytes
  // kept it busy for more than 10 s). The walk above refuses such data
  // first, at a cost linear in its length.
  const std::size_t data_at = bt_bytes.find("\ndata\n", id_at);
  std::size_t walked = data_at == std::string::npos ? 0 : data_at + 6;
  if (data_at == std::string::npos || !WalkBinaryNode(bt_bytes, &walked, 0)) {
    return absl::InvalidArgumentError(
        "corrupt OctoMap .bt data: its nodes run past the end of the data or deeper than 16 levels");
  }
  auto impl = std::make_unique<Impl>(0.1);
  std::istringstream in(bt_bytes, std::ios::in | std::ios::binary);
  bool ok = false;
  try {
    ok = impl->tree.readBinary(in);
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrFormat("corrupt OctoMap .bt data: %s", e.what()));
  }
  if (!ok) {
    return absl::InvalidArgumentError("corrupt OctoMap .bt data: the tree could not be read (bad header or size)");
  }
  // A stream that ended early leaves a partial tree without an error from
  // OctoMap: compare the nodes read with the count the header declares, and
  // refuse a partial map rather than plan on half of one.
  const std::size_t size_at = bt_bytes.find("\nsize ");
  const std::size_t declared =
      size_at == std::string::npos ? 0 : std::strtoull(bt_bytes.c_str() + size_at + 6, nullptr, 10);
  if (in.fail() || impl->tree.size() != declared) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "corrupt OctoMap .bt data: the header declares %d nodes but %d could be read (truncated?)", declared,
        impl->tree.size()));
  }
  const double res = impl->tree.getResolution();
  if (!(std::isfinite(res) && res >= 1e-3 && res <= 100.0)) {
    return absl::InvalidArgumentError(absl::StrFormat("OctoMap .bt resolution %g m is outside [0.001, 100]", res));
  }
  return OccupancyMap(std::move(impl));
}

std::size_t OccupancyMap::InsertScan(const Vec3& origin_m, const std::vector<Point3f>& points, double max_range_m) {
  if (!origin_m.allFinite()) return points.size();
  octomap::Pointcloud cloud;
  cloud.reserve(points.size());
  std::size_t skipped = 0;
  for (const Point3f& p : points) {
    if (!p.allFinite()) {
      ++skipped;
      continue;
    }
    cloud.push_back(p.x(), p.y(), p.z());
  }
  const octomap::point3d origin(static_cast<float>(origin_m.x()), static_cast<float>(origin_m.y()),
                                static_cast<float>(origin_m.z()));
  impl_->tree.insertPointCloud(cloud, origin, max_range_m > 0.0 ? max_range_m : -1.0);
  return skipped;
}

std::size_t OccupancyMap::InsertHits(const std::vector<Point3f>& points) {
  std::size_t inserted = 0;
  for (const Point3f& p : points) {
    if (!p.allFinite()) continue;
    impl_->tree.updateNode(octomap::point3d(p.x(), p.y(), p.z()), true, /*lazy_eval=*/true);
    ++inserted;
  }
  impl_->tree.updateInnerOccupancy();
  return inserted;
}

VoxelState OccupancyMap::State(const Vec3& p) const {
  if (!p.allFinite()) return VoxelState::kUnknown;
  const octomap::OcTreeNode* node = impl_->tree.search(p.x(), p.y(), p.z());
  if (node == nullptr) return VoxelState::kUnknown;
  return impl_->tree.isNodeOccupied(node) ? VoxelState::kOccupied : VoxelState::kFree;
}

bool OccupancyMap::IsOccupied(const Vec3& p, UnknownAs unknown_as) const {
  const VoxelState s = State(p);
  return s == VoxelState::kOccupied || (s == VoxelState::kUnknown && unknown_as == UnknownAs::kOccupied);
}

void OccupancyMap::ExportTo(EsdfMap& grid) const {
  const Index3& n = grid.dims();
  Index3 g;
  for (g.z() = grid.window_min().z(); g.z() < grid.window_min().z() + n.z(); ++g.z()) {
    for (g.y() = grid.window_min().y(); g.y() < grid.window_min().y() + n.y(); ++g.y()) {
      for (g.x() = grid.window_min().x(); g.x() < grid.window_min().x() + n.x(); ++g.x()) {
        grid.SetState(g, State(grid.CenterOf(g)));
      }
    }
  }
}

std::string OccupancyMap::ToBinary() const {
  std::ostringstream out(std::ios::out | std::ios::binary);
  impl_->tree.writeBinaryConst(out);
  return out.str();
}

double OccupancyMap::resolution_m() const { return impl_->tree.getResolution(); }
std::size_t OccupancyMap::LeafCount() const { return impl_->tree.getNumLeafNodes(); }

std::size_t OccupancyMap::OccupiedLeafCount() const {
  std::size_t count = 0;
  for (auto it = impl_->tree.begin_leafs(), end = impl_->tree.end_leafs(); it != end; ++it) {
    count += impl_->tree.isNodeOccupied(*it) ? 1 : 0;
  }
  return count;
}

std::size_t OccupancyMap::MemoryBytes() const { return impl_->tree.memoryUsage(); }

Box OccupancyMap::ContentBounds() const {
  if (impl_->tree.size() == 0) return Box{};
  Box b;
  impl_->tree.getMetricMin(b.min_m.x(), b.min_m.y(), b.min_m.z());
  impl_->tree.getMetricMax(b.max_m.x(), b.max_m.y(), b.max_m.z());
  return b;
}

}  // namespace aloft
