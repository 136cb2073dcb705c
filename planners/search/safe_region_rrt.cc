#include "planners/search/safe_region_rrt.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>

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

absl::Status ValidateRrtOptions(const SafeRegionRrtOptions& o) {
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
  return absl::OkStatus();
}

// The radius at p for a given distance to the nearest point (see
// SafeRegionRadius).
double RadiusFromDistance(const SafeRegionRrtOptions& o, const Vec3& p, double nearest_m) {
  const double to_faces = std::min((p - o.bounds.min_m).minCoeff(), (o.bounds.max_m - p).minCoeff());
  return std::min({nearest_m - o.margin_m, o.max_radius_m, to_faces});
}

// Steps up the distance field for an off-line candidate (ResampleCorridor):
// on limits_bench's first 3 maps at 0.1 m (scratch runs), fixed pushes of
// 0.5 and 1 radius from the sample gave 78 pieces and 36.0 s, pushes of
// 0.5, 1, 2 and 4 radii 58 pieces and 34.5 s, these steps 60 and 33.6 s.
constexpr int kOffLinePushes = 4;

}  // namespace

double SafeRegionRadius(const KdTree& map, const SafeRegionRrtOptions& o, const Vec3& p) {
  return RadiusFromDistance(o, p, map.NearestDistance(p));
}

std::vector<Sphere> ResampleCorridor(const KdTree& map, const std::vector<Sphere>& chain, const Vec3& start_m,
                                     const Vec3& goal_m, const SafeRegionRrtOptions& o, double min_overlap_m,
                                     double step_m, double shortcut_radius_m, bool off_line) {
  if (chain.empty() || !(step_m > 0.0)) return chain;
  // Candidates, in order along the line start, chain centres, goal: the
  // chain's own spheres at its centres (the first as it is, it holds the
  // start), and spheres every step_m between them, as large as the map
  // allows.
  struct Candidate {
    Sphere sphere;
    int vertex = -1;  // chain index when it is the chain's sphere
    double arc_m = 0.0;  // position along the line
  };
  std::vector<Candidate> nodes;
  std::vector<Vec3> line = {start_m};
  std::vector<int> vertex = {0};  // chain index of each line point (-1: the goal)
  for (std::size_t k = 1; k < chain.size(); ++k) {
    line.push_back(chain[k].center_m);
    vertex.push_back(static_cast<int>(k));
  }
  line.push_back(goal_m);
  vertex.push_back(-1);
  if (shortcut_radius_m > 0.0) {
    // The line shortened: from each kept point, the farthest later one whose
    // straight way keeps spheres of shortcut_radius_m at every step_m
    // (those candidates then overlap each other 2 r - step deep, so the
    // shortened line is always a way through).
    const auto roomy = [&](const Vec3& a, const Vec3& b) {
      const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / step_m)));
      for (int i = 0; i <= steps; ++i) {
        if (SafeRegionRadius(map, o, a + (b - a) * (static_cast<double>(i) / steps)) < shortcut_radius_m) return false;
      }
      return true;
    };
    std::vector<Vec3> short_line = {line.front()};
    std::vector<int> short_vertex = {vertex.front()};
    for (std::size_t k = 0; k + 1 < line.size();) {
      std::size_t next = k + 1;  // the chain's own link
      while (next + 1 < line.size() && roomy(line[k], line[next + 1])) ++next;
      short_line.push_back(line[next]);
      short_vertex.push_back(vertex[next]);
      k = next;
    }
    line = std::move(short_line);
    vertex = std::move(short_vertex);
  }
  double arc_m = 0.0;
  for (std::size_t k = 0; k + 1 < line.size(); ++k) {
    if (vertex[k] >= 0) nodes.push_back({chain[static_cast<std::size_t>(vertex[k])], vertex[k], arc_m});
    const double length_m = (line[k + 1] - line[k]).norm();
    const int steps = std::max(1, static_cast<int>(std::ceil(length_m / step_m)));
    for (int i = 1; i < steps; ++i) {
      const double f = static_cast<double>(i) / steps;
      const Vec3 p = line[k] + (line[k + 1] - line[k]) * f;
      const auto [nearest_m, nearest] = map.Nearest(p);
      const double r = RadiusFromDistance(o, p, nearest_m);
      if (r >= o.min_radius_m) nodes.push_back({{p, r}, -1, arc_m + f * length_m});
      if (!off_line || nearest < 0 || !(nearest_m > 0.0)) continue;
      // Off the line: the centre climbs the distance field, each step away
      // from its nearest point by its own radius, while the sphere grows
      // and still holds p. Beside a lone pillar it doubles at each step;
      // one sphere then covers what took two or three on the line.
      Vec3 c = p;
      double c_nearest_m = nearest_m, last_r = r;
      std::int64_t c_index = nearest;
      for (int push = 0; push < kOffLinePushes && c_index >= 0 && c_nearest_m > 0.0; ++push) {
        const Vec3 away = (c - map.points()[static_cast<std::size_t>(c_index)].cast<double>()) / c_nearest_m;
        c += away * std::max(last_r, o.min_radius_m);
        std::tie(c_nearest_m, c_index) = map.Nearest(c);
        const double rc = RadiusFromDistance(o, c, c_nearest_m);
        if (!(rc > last_r + 1e-3) || !((c - p).norm() < rc)) break;
        if (rc >= o.min_radius_m) nodes.push_back({{c, rc}, -1, arc_m + f * length_m});
        last_r = rc;
      }
    }
    arc_m += length_m;
  }
  const double goal_r = SafeRegionRadius(map, o, goal_m);
  if (goal_r >= o.min_radius_m) nodes.push_back({{goal_m, goal_r}, -1, arc_m});
  const auto depth = [](const Sphere& a, const Sphere& b) {
    return a.radius_m + b.radius_m - (a.center_m - b.center_m).norm();
  };
  // Fewest spheres from the first to one that holds the goal, over links
  // that overlap min_overlap_m deep (or half the smaller radius, in narrow
  // places), plus the chain's own links: the chain is always a way through.
  const std::size_t n = nodes.size();
  constexpr int kUnreached = std::numeric_limits<int>::max();
  std::vector<int> count(n, kUnreached), from(n, -1);
  count[0] = 1;
  int end = -1;
  for (std::size_t i = 0; i < n && end < 0; ++i) {
    if (count[i] == kUnreached) continue;
    const Sphere& a = nodes[i].sphere;
    if ((goal_m - a.center_m).norm() < a.radius_m) {
      end = static_cast<int>(i);  // candidates are in line order: the first to hold it has the fewest
      break;
    }
    for (std::size_t j = i + 1; j < n; ++j) {
      const Sphere& b = nodes[j].sphere;
      // Links are searched within four radii of line length (beyond that
      // the line would have to double back), so the search stays linear in
      // the candidates. The chain's own next sphere is always inside that:
      // consecutive centres are less than two radii apart.
      if (nodes[j].arc_m - nodes[i].arc_m > 4.0 * o.max_radius_m) break;
      const bool chain_link = nodes[i].vertex >= 0 && nodes[j].vertex == nodes[i].vertex + 1;
      const double d = depth(a, b);
      const bool linked = chain_link ? d > 0.0 : d >= std::min(min_overlap_m, 0.5 * std::min(a.radius_m, b.radius_m));
      if (linked && count[i] + 1 < count[j]) {
        count[j] = count[i] + 1;
        from[j] = static_cast<int>(i);
      }
    }
  }
  if (end < 0) return chain;  // cannot happen: the chain's last sphere holds the goal
  std::vector<Sphere> out;
  for (int i = end; i >= 0; i = from[static_cast<std::size_t>(i)]) out.push_back(nodes[static_cast<std::size_t>(i)].sphere);
  std::reverse(out.begin(), out.end());
  return out.size() < chain.size() ? out : chain;
}

absl::StatusOr<SafeRegionTree> SafeRegionTree::Create(const KdTree& map, const Vec3& start_m, const Vec3& goal_m,
                                                      const SafeRegionRrtOptions& o) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", start_m));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal", goal_m));
  ALOFT_RETURN_IF_ERROR(ValidateRrtOptions(o));
  for (const auto& [what, p] : {std::pair<const char*, Vec3>{"start", start_m}, {"goal", goal_m}}) {
    if (!o.bounds.Contains(p)) {
      return absl::OutOfRangeError(absl::StrFormat("%s (%g, %g, %g) lies outside the sampling bounds", what, p.x(),
                                                   p.y(), p.z()));
    }
    if (SafeRegionRadius(map, o, p) < 0.0) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%s (%g, %g, %g) is within %.3f m of a map point (margin %.3f m)", what, p.x(), p.y(), p.z(),
          map.NearestDistance(p), o.margin_m));
    }
  }
  SafeRegionTree t;
  t.goal_m_ = goal_m;
  t.best_cost_m_ = std::numeric_limits<double>::infinity();
  t.nodes_.push_back({Sphere{start_m, std::max(SafeRegionRadius(map, o, start_m), 0.0)}, -1, 0.0});
  t.children_.emplace_back();
  t.ConsiderGoal(0);
  return t;
}

void SafeRegionTree::ConsiderGoal(int n) {
  const SafeRegionNode& node = nodes_[static_cast<std::size_t>(n)];
  const double d = (goal_m_ - node.sphere.center_m).norm();
  if (d > node.sphere.radius_m) return;
  if (node.cost_m + d < best_cost_m_) {
    if (best_goal_ < 0) first_cost_m_ = node.cost_m + d;
    best_cost_m_ = node.cost_m + d;
    best_goal_ = n;
  }
}

void SafeRegionTree::FindBestGoal() {
  best_goal_ = -1;
  best_cost_m_ = std::numeric_limits<double>::infinity();
  const double first = first_cost_m_;
  for (std::size_t i = 0; i < nodes_.size(); ++i) ConsiderGoal(static_cast<int>(i));
  if (first > 0.0) first_cost_m_ = first;
}

void SafeRegionTree::Index() {
  std::vector<Point3f> centres;
  centres.reserve(nodes_.size());
  for (const SafeRegionNode& n : nodes_) centres.push_back(n.sphere.center_m.cast<float>());
  index_.Build(std::move(centres));
  indexed_ = nodes_.size();
}

int SafeRegionTree::NearestNode(const Vec3& p, double* distance_m) const {
  int best = -1;
  double best_d = std::numeric_limits<double>::infinity();
  if (indexed_ > 0) {
    const auto [d, i] = index_.Nearest(p);
    if (i >= 0) {
      best = static_cast<int>(index_.OriginalIndex(static_cast<std::size_t>(i)));
      best_d = (nodes_[static_cast<std::size_t>(best)].sphere.center_m - p).norm();
    }
  }
  for (std::size_t i = indexed_; i < nodes_.size(); ++i) {
    const double d = (nodes_[i].sphere.center_m - p).norm();
    if (d < best_d) {
      best_d = d;
      best = static_cast<int>(i);
    }
  }
  *distance_m = best_d;
  return best;
}

std::vector<int> SafeRegionTree::NodesWithin(const Vec3& p, double radius_m) const {
  std::vector<int> out;
  if (indexed_ > 0) {
    // Float storage: widen a little; callers test the exact condition.
    for (const std::int64_t i : index_.Radius(p, radius_m + 1e-3)) {
      out.push_back(static_cast<int>(index_.OriginalIndex(static_cast<std::size_t>(i))));
    }
  }
  for (std::size_t i = indexed_; i < nodes_.size(); ++i) {
    if ((nodes_[i].sphere.center_m - p).norm() <= radius_m + 1e-3) out.push_back(static_cast<int>(i));
  }
  std::sort(out.begin(), out.end());  // the order of the former full scan
  return out;
}

bool SafeRegionTree::Holds(const Vec3& p_m) const {
  for (const SafeRegionNode& n : nodes_) {
    if ((p_m - n.sphere.center_m).norm() <= n.sphere.radius_m) return true;
  }
  return false;
}

absl::Status SafeRegionTree::Grow(const KdTree& map, const SafeRegionRrtOptions& o, Rng& rng) {
  ALOFT_RETURN_IF_ERROR(ValidateRrtOptions(o));
  const Vec3 start_m = nodes_[static_cast<std::size_t>(root_)].sphere.center_m;
  int after_reach = 0;
  last_iterations_ = 0;
  for (int it = 0; it < o.max_iterations && static_cast<int>(nodes_.size()) < o.max_nodes; ++it) {
    last_iterations_ = it + 1;
    if (best_goal_ >= 0 && after_reach++ >= o.refine_iterations) break;
    if (o.stop.ShouldStop(static_cast<std::uint64_t>(it))) break;
    Vec3 sample;
    if (rng.Uniform(0.0, 1.0) < o.goal_bias) {
      sample = goal_m_;
    } else if (o.informed_sampling && best_goal_ >= 0) {
      sample = SampleEllipsoid(start_m, goal_m_, best_cost_m_, rng);
      if (!o.bounds.Contains(sample)) continue;
    } else {
      sample = rng.UniformInBox(o.bounds);
    }
    Extend(map, o, sample);
  }
  return absl::OkStatus();
}

void SafeRegionTree::Extend(const KdTree& map, const SafeRegionRrtOptions& o, const Vec3& sample) {
  // The nearest node by centre distance; the index is rebuilt once the
  // unindexed tail holds a quarter of the nodes (amortized O(1) a node).
  if (nodes_.size() - indexed_ > std::max<std::size_t>(64, nodes_.size() / 4)) Index();
  double nearest_d = 0.0;
  const int nearest = NearestNode(sample, &nearest_d);
  const Sphere& ns = nodes_[static_cast<std::size_t>(nearest)].sphere;
  if (nearest_d <= ns.radius_m) return;  // already covered
  // Steer onto the nearest sphere's surface, towards the sample.
  Vec3 center = ns.center_m + (sample - ns.center_m) * (ns.radius_m / nearest_d);
  if (!o.bounds.Contains(center)) return;
  const auto [nearest_m, nearest_point] = map.Nearest(center);
  double radius = RadiusFromDistance(o, center, nearest_m);
  if (radius < o.min_radius_m) {
    if (!o.retract_small_spheres || nearest_point < 0) return;
    // Too close to a point: retract towards the middle of the free space,
    // away from the nearest point, by half the nearest sphere's radius,
    // and back inside that sphere (so the two still overlap).
    const Vec3 away = center - map.points()[static_cast<std::size_t>(nearest_point)].cast<double>();
    const double an = away.norm();
    if (!(an > 0.0)) return;
    const Vec3 retracted = center + away * (0.5 * ns.radius_m / an);
    const Vec3 inside = ns.center_m + (retracted - ns.center_m) *
                                          std::min(1.0, 0.95 * ns.radius_m / std::max((retracted - ns.center_m).norm(), 1e-12));
    if (!o.bounds.Contains(inside)) return;
    const double r2 = SafeRegionRadius(map, o, inside);
    if (r2 < o.min_radius_m) return;
    center = inside;
    radius = r2;
  }
  // Near set: every node whose sphere overlaps the new one; the parent is
  // the one with the shortest path through the centres.
  // Spheres that overlap or hold the new one have their centres within
  // radius + max_radius_m of its centre.
  std::vector<int> near;
  int parent = -1;
  double parent_cost = std::numeric_limits<double>::infinity();
  bool redundant = false;
  for (const int candidate : NodesWithin(center, radius + o.max_radius_m)) {
    const auto i = static_cast<std::size_t>(candidate);
    const double d = (nodes_[i].sphere.center_m - center).norm();
    if (d + radius <= nodes_[i].sphere.radius_m) redundant = true;  // inside an existing sphere
    if (d >= nodes_[i].sphere.radius_m + radius - o.min_overlap_m) continue;
    near.push_back(static_cast<int>(i));
    if (nodes_[i].cost_m + d < parent_cost) {
      parent_cost = nodes_[i].cost_m + d;
      parent = static_cast<int>(i);
    }
  }
  if (redundant || parent < 0) return;
  const int id = static_cast<int>(nodes_.size());
  nodes_.push_back({Sphere{center, radius}, parent, parent_cost});
  children_.emplace_back();
  children_[static_cast<std::size_t>(parent)].push_back(id);
  // Rewire: neighbours that are cheaper through the new node.
  for (const int i : near) {
    if (i == parent || i == root_) continue;
    SafeRegionNode& node = nodes_[static_cast<std::size_t>(i)];
    const double via = parent_cost + (node.sphere.center_m - center).norm();
    if (via + 1e-12 >= node.cost_m) continue;
    auto& siblings = children_[static_cast<std::size_t>(node.parent)];
    siblings.erase(std::remove(siblings.begin(), siblings.end(), i), siblings.end());
    node.parent = id;
    node.cost_m = via;
    children_[static_cast<std::size_t>(id)].push_back(i);
    PropagateCost(nodes_, children_, i);
  }
  // Costs may have dropped anywhere: re-check the goal spheres.
  ConsiderGoal(id);
  if (best_goal_ >= 0) {
    const SafeRegionNode& g = nodes_[static_cast<std::size_t>(best_goal_)];
    best_cost_m_ = g.cost_m + (goal_m_ - g.sphere.center_m).norm();
    for (const int i : near) ConsiderGoal(i);
  }
}

void SafeRegionTree::Compact(const std::vector<char>& keep) {
  std::vector<int> remap(nodes_.size(), -1);
  std::vector<SafeRegionNode> kept;
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    if (!keep[i]) continue;
    remap[i] = static_cast<int>(kept.size());
    kept.push_back(nodes_[i]);
  }
  for (SafeRegionNode& n : kept) {
    if (n.parent >= 0) n.parent = remap[static_cast<std::size_t>(n.parent)];
  }
  root_ = remap[static_cast<std::size_t>(root_)];
  nodes_ = std::move(kept);
  indexed_ = 0;  // renumbered: rebuilt on the next Grow
  index_ = KdTree();
  children_.assign(nodes_.size(), {});
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    if (nodes_[i].parent >= 0) children_[static_cast<std::size_t>(nodes_[i].parent)].push_back(static_cast<int>(i));
  }
  FindBestGoal();
}

void SafeRegionTree::RecomputeCosts() {
  nodes_[static_cast<std::size_t>(root_)].cost_m = 0.0;
  PropagateCost(nodes_, children_, root_);
}

int SafeRegionTree::Prune() {
  if (best_goal_ < 0) return 0;
  std::vector<char> keep(nodes_.size(), 1);
  int removed = 0;
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    const SafeRegionNode& n = nodes_[i];
    // No path through n can be shorter than this (triangle inequality).
    const double bound = n.cost_m + (goal_m_ - n.sphere.center_m).norm();
    if (static_cast<int>(i) != root_ && bound > best_cost_m_ + 1e-9) {
      keep[i] = 0;
      ++removed;
    }
  }
  if (removed > 0) Compact(keep);
  return removed;
}

SafeRegionRevalidation SafeRegionTree::Revalidate(const KdTree& map, const SafeRegionRrtOptions& o) {
  SafeRegionRevalidation stats;
  // Most promising first; a child's bound is never below its parent's, and
  // its cost is larger, so parents come first.
  std::vector<int> order(nodes_.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
  auto bound = [&](int i) {
    const SafeRegionNode& n = nodes_[static_cast<std::size_t>(i)];
    return n.cost_m + (goal_m_ - n.sphere.center_m).norm();
  };
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    const double ba = bound(a), bb = bound(b);
    if (ba != bb) return ba < bb;
    return nodes_[static_cast<std::size_t>(a)].cost_m < nodes_[static_cast<std::size_t>(b)].cost_m;
  });
  std::vector<char> keep(nodes_.size(), 1);
  for (const int i : order) {
    SafeRegionNode& n = nodes_[static_cast<std::size_t>(i)];
    if (n.parent >= 0 && !keep[static_cast<std::size_t>(n.parent)]) {
      keep[static_cast<std::size_t>(i)] = 0;
      continue;
    }
    ++stats.checked;
    const double r = SafeRegionRadius(map, o, n.sphere.center_m);
    if (r < n.sphere.radius_m) {
      n.sphere.radius_m = std::max(r, 0.0);
      ++stats.shrunk;
    }
    if (i == root_) continue;  // the vehicle's sphere stays, however small
    const SafeRegionNode& p = nodes_[static_cast<std::size_t>(n.parent)];
    const bool overlaps =
        (n.sphere.center_m - p.sphere.center_m).norm() < n.sphere.radius_m + p.sphere.radius_m - o.min_overlap_m;
    if (n.sphere.radius_m < o.min_radius_m || !overlaps) keep[static_cast<std::size_t>(i)] = 0;
  }
  // Children whose parent was cut after them in the order (equal bounds).
  bool changed = true;
  while (changed) {
    changed = false;
    for (std::size_t i = 0; i < nodes_.size(); ++i) {
      if (keep[i] && nodes_[i].parent >= 0 && !keep[static_cast<std::size_t>(nodes_[i].parent)]) {
        keep[i] = 0;
        changed = true;
      }
    }
  }
  for (const char k : keep) stats.cut += k ? 0 : 1;
  Compact(keep);
  return stats;
}

absl::Status SafeRegionTree::Reroot(const Vec3& p_m) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("new root", p_m));
  int best = -1;
  double depth = -1.0;
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    const double d = nodes_[i].sphere.radius_m - (p_m - nodes_[i].sphere.center_m).norm();
    if (d >= 0.0 && d > depth) {
      depth = d;
      best = static_cast<int>(i);
    }
  }
  if (best < 0) {
    return absl::FailedPreconditionError(
        absl::StrFormat("no sphere of the tree holds (%g, %g, %g)", p_m.x(), p_m.y(), p_m.z()));
  }
  // Reverse the parent links on the path from the old root.
  int child = -1;
  for (int n = best; n >= 0;) {
    const int up = nodes_[static_cast<std::size_t>(n)].parent;
    nodes_[static_cast<std::size_t>(n)].parent = child;
    child = n;
    n = up;
  }
  root_ = best;
  children_.assign(nodes_.size(), {});
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    if (nodes_[i].parent >= 0) children_[static_cast<std::size_t>(nodes_[i].parent)].push_back(static_cast<int>(i));
  }
  RecomputeCosts();
  FindBestGoal();
  return absl::OkStatus();
}

SafeRegionRrtResult SafeRegionTree::Result() const {
  SafeRegionRrtResult result;
  result.tree = nodes_;
  result.iterations = last_iterations_;
  result.first_path_cost_m = first_cost_m_;
  if (best_goal_ < 0) return result;
  result.reached = true;
  result.path_cost_m = best_cost_m_;
  for (int n = best_goal_; n >= 0; n = nodes_[static_cast<std::size_t>(n)].parent) {
    result.corridor.push_back(nodes_[static_cast<std::size_t>(n)].sphere);
  }
  std::reverse(result.corridor.begin(), result.corridor.end());
  return result;
}

absl::StatusOr<SafeRegionRrtResult> PlanSafeRegionRrt(const KdTree& map, const Vec3& start_m, const Vec3& goal_m,
                                                      const SafeRegionRrtOptions& o, Rng& rng) {
  ALOFT_ASSIGN_OR_RETURN(SafeRegionTree tree, SafeRegionTree::Create(map, start_m, goal_m, o));
  ALOFT_RETURN_IF_ERROR(tree.Grow(map, o, rng));
  return tree.Result();
}

}  // namespace aloft
