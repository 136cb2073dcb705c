#include "planners/search/safe_region_rrt.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"

namespace aloft {

namespace {

// Recomputes the costs below `node` after its cost changed (rewiring).
void PropagateCost(std::vector<SafeRegionNode>& tree, const std::vector<std::vector<int>>& children, int node) {
  std::vector<int> stack = {node};
  while (!stack.empty()) {
    const int n = stack.back();
    stack.pop_back();
    for (const int c : children[static_cast<std::size_t>(n)]) {
      SafeRegionNode& child = tree[static_cast<std::size_t>(c)];
      child.cost_m = tree[static_cast<std::size_t>(n)].cost_m + (child.sphere.center_m - tree[static_cast<std::size_t>(n)].sphere.center_m).norm();
      stack.push_back(c);
    }
  }
}

// Uniform sample of the prolate ellipsoid |x - a| + |x - b| <= c (c > |b - a|).
Vec3 SampleEllipsoid(const Vec3& a, const Vec3& b, double c, Rng& rng) {
  const double d = (b - a).norm();
  Vec3 u;
  do {
    u = Vec3(rng.Uniform(-1, 1), rng.Uniform(-1, 1), rng.Uniform(-1, 1));
  } while (u.squaredNorm() > 1.0);
  const double minor = 0.5 * std::sqrt(std::max(c * c - d * d, 0.0));
  // An orthonormal frame with its first axis along b - a.
  const Vec3 e1 = d > 0.0 ? Vec3((b - a) / d) : Vec3::UnitX();
  const Vec3 helper = std::abs(e1.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  const Vec3 e2 = e1.cross(helper).normalized();
  const Vec3 e3 = e1.cross(e2);
  return 0.5 * (a + b) + e1 * (0.5 * c * u.x()) + e2 * (minor * u.y()) + e3 * (minor * u.z());
}

}  // namespace

absl::StatusOr<SafeRegionRrtResult> PlanSafeRegionRrt(const KdTree& map, const Vec3& start_m, const Vec3& goal_m,
                                                      const SafeRegionRrtOptions& o, Rng& rng) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", start_m));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal", goal_m));
  ALOFT_RETURN_IF_ERROR(CheckFinite("bounds.min_m", o.bounds.min_m));
  ALOFT_RETURN_IF_ERROR(CheckFinite("bounds.max_m", o.bounds.max_m));
  if (o.bounds.IsEmpty()) return absl::InvalidArgumentError("the sampling bounds are empty");
  if (!(o.margin_m >= 0.0 && o.min_radius_m > 0.0 && o.max_radius_m >= o.min_radius_m && o.goal_bias >= 0.0 &&
        o.goal_bias <= 1.0 && o.max_nodes > 0 && o.max_iterations > 0 && o.refine_iterations >= 0 &&
        o.min_overlap_m >= 0.0 && o.min_overlap_m <= o.min_radius_m)) {
    return absl::InvalidArgumentError(
        "need margin >= 0, 0 < min_radius <= max_radius, 0 <= min_overlap <= min_radius, goal_bias in [0, 1] and "
        "positive node and iteration caps");
  }
  auto radius_at = [&](const Vec3& p) { return std::min(map.NearestDistance(p) - o.margin_m, o.max_radius_m); };
  for (const auto& [what, p] : {std::pair<const char*, Vec3>{"start", start_m}, {"goal", goal_m}}) {
    const double r = radius_at(p);
    if (r < 0.0) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%s (%g, %g, %g) is within %.3f m of a map point (margin %.3f m)", what, p.x(), p.y(), p.z(),
          map.NearestDistance(p), o.margin_m));
    }
  }
  SafeRegionRrtResult result;
  std::vector<SafeRegionNode>& tree = result.tree;
  std::vector<std::vector<int>> children;
  tree.push_back({Sphere{start_m, std::max(radius_at(start_m), 0.0)}, -1, 0.0});
  children.emplace_back();
  int best_goal = -1;
  double best_cost = std::numeric_limits<double>::infinity();
  auto consider_goal = [&](int n) {
    const SafeRegionNode& node = tree[static_cast<std::size_t>(n)];
    const double d = (goal_m - node.sphere.center_m).norm();
    if (d > node.sphere.radius_m) return;
    if (node.cost_m + d < best_cost) {
      if (best_goal < 0) result.first_path_cost_m = node.cost_m + d;
      best_cost = node.cost_m + d;
      best_goal = n;
    }
  };
  consider_goal(0);
  int after_reach = 0;
  for (int it = 0; it < o.max_iterations && static_cast<int>(tree.size()) < o.max_nodes; ++it) {
    result.iterations = it + 1;
    if (best_goal >= 0 && after_reach++ >= o.refine_iterations) break;
    if (o.stop.ShouldStop(static_cast<std::uint64_t>(it))) break;
    Vec3 sample;
    if (rng.Uniform(0.0, 1.0) < o.goal_bias) {
      sample = goal_m;
    } else if (o.informed_sampling && best_goal >= 0) {
      sample = SampleEllipsoid(start_m, goal_m, best_cost, rng);
      if (!o.bounds.Contains(sample)) continue;
    } else {
      sample = rng.UniformInBox(o.bounds);
    }
    // The nearest node by centre distance.
    int nearest = 0;
    double nearest_d = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < tree.size(); ++i) {
      const double d = (tree[i].sphere.center_m - sample).norm();
      if (d < nearest_d) {
        nearest_d = d;
        nearest = static_cast<int>(i);
      }
    }
    const Sphere& ns = tree[static_cast<std::size_t>(nearest)].sphere;
    if (nearest_d <= ns.radius_m) continue;  // already covered
    // Steer onto the nearest sphere's surface, towards the sample.
    const Vec3 center = ns.center_m + (sample - ns.center_m) * (ns.radius_m / nearest_d);
    if (!o.bounds.Contains(center)) continue;
    const double radius = radius_at(center);
    if (radius < o.min_radius_m) continue;
    // Near set: every node whose sphere overlaps the new one; the parent is
    // the one with the shortest path through the centres.
    std::vector<int> near;
    int parent = -1;
    double parent_cost = std::numeric_limits<double>::infinity();
    bool redundant = false;
    for (std::size_t i = 0; i < tree.size(); ++i) {
      const double d = (tree[i].sphere.center_m - center).norm();
      if (d + radius <= tree[i].sphere.radius_m) redundant = true;  // inside an existing sphere
      if (d >= tree[i].sphere.radius_m + radius - o.min_overlap_m) continue;
      near.push_back(static_cast<int>(i));
      if (tree[i].cost_m + d < parent_cost) {
        parent_cost = tree[i].cost_m + d;
        parent = static_cast<int>(i);
      }
    }
    if (redundant || parent < 0) continue;
    const int id = static_cast<int>(tree.size());
    tree.push_back({Sphere{center, radius}, parent, parent_cost});
    children.emplace_back();
    children[static_cast<std::size_t>(parent)].push_back(id);
    // Rewire: neighbours that are cheaper through the new node.
    for (const int i : near) {
      if (i == parent || i == 0) continue;
      SafeRegionNode& node = tree[static_cast<std::size_t>(i)];
      const double via = parent_cost + (node.sphere.center_m - center).norm();
      if (via + 1e-12 >= node.cost_m) continue;
      auto& siblings = children[static_cast<std::size_t>(node.parent)];
      siblings.erase(std::remove(siblings.begin(), siblings.end(), i), siblings.end());
      node.parent = id;
      node.cost_m = via;
      children[static_cast<std::size_t>(id)].push_back(i);
      PropagateCost(tree, children, i);
    }
    // Costs may have dropped anywhere: re-check the goal spheres.
    consider_goal(id);
    if (best_goal >= 0) {
      const SafeRegionNode& g = tree[static_cast<std::size_t>(best_goal)];
      best_cost = g.cost_m + (goal_m - g.sphere.center_m).norm();
      for (const int i : near) consider_goal(i);
    }
  }
  if (best_goal < 0) return result;
  result.reached = true;
  result.path_cost_m = best_cost;
  for (int n = best_goal; n >= 0; n = tree[static_cast<std::size_t>(n)].parent) {
    result.corridor.push_back(tree[static_cast<std::size_t>(n)].sphere);
  }
  std::reverse(result.corridor.begin(), result.corridor.end());
  return result;
}

}  // namespace aloft
