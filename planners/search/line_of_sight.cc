#include "planners/search/line_of_sight.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace aloft {

std::vector<Index3> VoxelLine(const Index3& a, const Index3& b) {
  // 3-D DDA (Amanatides and Woo) in voxel units from a's centre: the
  // parameter t in [0, 1] at which the segment crosses the next face along
  // each axis; always step the axis that crosses first.
  const Index3 d = b - a;
  Index3 step = Index3::Zero();
  Vec3 t_next = Vec3::Constant(std::numeric_limits<double>::infinity());
  Vec3 t_delta = Vec3::Constant(std::numeric_limits<double>::infinity());
  for (int i = 0; i < 3; ++i) {
    if (d[i] == 0) continue;
    step[i] = d[i] > 0 ? 1 : -1;
    t_delta[i] = 1.0 / std::abs(d[i]);
    t_next[i] = 0.5 * t_delta[i];
  }
  std::vector<Index3> out;
  out.reserve(static_cast<std::size_t>(d.cwiseAbs().sum() + 1));
  Index3 g = a;
  out.push_back(g);
  while (g != b) {
    int axis = 0;
    for (int i = 1; i < 3; ++i) {
      if (t_next[i] < t_next[axis]) axis = i;
    }
    g[axis] += step[axis];
    t_next[axis] += t_delta[axis];
    out.push_back(g);
  }
  return out;
}

bool LineOfSight(const EsdfMap& esdf, const Index3& a, const Index3& b, double robot_radius_m, double margin_m) {
  const std::int32_t min_squared = esdf.SquaredThreshold(robot_radius_m + EffectiveMargin(esdf, margin_m));
  for (const Index3& g : VoxelLine(a, b)) {
    if (!esdf.InWindow(g) || esdf.SignedSquaredDistanceVoxels(g) < min_squared) return false;
  }
  return true;
}

std::vector<GridPathNode> ShortenGridPath(const EsdfMap& esdf, const std::vector<GridPathNode>& path,
                                          double robot_radius_m, double margin_m, double max_speed_mps,
                                          std::vector<int>* corners) {
  if (corners != nullptr) corners->clear();
  if (path.size() < 2) {
    if (corners != nullptr && !path.empty()) corners->push_back(0);
    return path;
  }
  const auto visible = [&](std::size_t i, std::size_t j) {
    return LineOfSight(esdf, path[i].voxel, path[j].voxel, robot_radius_m, margin_m);
  };
  const std::size_t last = path.size() - 1;
  std::vector<std::size_t> kept = {0};
  while (kept.back() < last) {
    const std::size_t from = kept.back();
    // Consecutive nodes share a face: always in sight of each other.
    std::size_t seen = from + 1, stride = 2;
    std::size_t blocked = last + 1;  // first node found out of sight
    while (seen < last) {
      const std::size_t probe = std::min(last, from + stride);
      if (!visible(from, probe)) {
        blocked = probe;
        break;
      }
      seen = probe;
      stride *= 2;
    }
    while (blocked <= last && blocked - seen > 1) {
      const std::size_t mid = seen + (blocked - seen) / 2;
      (visible(from, mid) ? seen : blocked) = mid;
    }
    kept.push_back(seen);
  }
  std::vector<GridPathNode> out;
  double arrival_s = 0.0;
  for (std::size_t k = 0; k + 1 < kept.size(); ++k) {
    const std::vector<Index3> line = VoxelLine(path[kept[k]].voxel, path[kept[k + 1]].voxel);
    if (corners != nullptr) corners->push_back(out.empty() ? 0 : static_cast<int>(out.size()) - 1);
    for (std::size_t i = (k == 0 ? 0 : 1); i < line.size(); ++i) {
      GridPathNode node;
      node.voxel = line[i];
      node.position_m = esdf.CenterOf(line[i]);
      if (!out.empty()) arrival_s += (node.position_m - out.back().position_m).norm() / max_speed_mps;
      node.arrival_s = arrival_s;
      out.push_back(node);
    }
  }
  if (corners != nullptr) corners->push_back(static_cast<int>(out.size()) - 1);
  return out;
}

}  // namespace aloft
