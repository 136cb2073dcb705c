#include "planners/map/forest.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace aloft {

double HorizontalDistanceToPolyline(const Vec3& p, const std::vector<Vec3>& polyline) {
  const Eigen::Vector2d q = p.head<2>();
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i + 1 < polyline.size(); ++i) {
    const Eigen::Vector2d a = polyline[i].head<2>();
    const Eigen::Vector2d b = polyline[i + 1].head<2>();
    const Eigen::Vector2d ab = b - a;
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0 ? std::clamp((q - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, (a + t * ab - q).norm());
  }
  if (polyline.size() == 1) best = (polyline[0].head<2>() - q).norm();
  return best;
}

bool InsideAnyPillar(const Forest& forest, const Vec3& p) {
  for (const Pillar& pillar : forest.pillars) {
    const double half = 0.5 * pillar.width_m;
    if (std::abs(p.x() - pillar.center_m.x()) <= half && std::abs(p.y() - pillar.center_m.y()) <= half &&
        p.z() >= pillar.center_m.z() && p.z() <= pillar.center_m.z() + pillar.height_m) {
      return true;
    }
  }
  return false;
}

Forest GenerateForest(const ForestOptions& options, Rng& rng) {
  Forest forest;
  const Box& b = options.bounds;
  const double spacing = options.surface_spacing_m;
  for (int i = 0; i < options.pillar_count; ++i) {
    Pillar pillar;
    pillar.width_m = rng.Uniform(options.min_width_m, options.max_width_m);
    pillar.height_m = std::min(rng.Uniform(options.min_height_m, options.max_height_m),
                               b.max_m.z() - b.min_m.z());
    pillar.center_m = Vec3(rng.Uniform(b.min_m.x(), b.max_m.x()),
                           rng.Uniform(b.min_m.y(), b.max_m.y()), b.min_m.z());
    if (!options.keep_clear_path_m.empty() &&
        HorizontalDistanceToPolyline(pillar.center_m, options.keep_clear_path_m) <
            options.keep_clear_m + pillar.width_m * std::sqrt(0.5)) {
      continue;  // would block the lane; the pillar count is an upper bound
    }
    forest.pillars.push_back(pillar);

    const double half = 0.5 * pillar.width_m;
    const int n_side = std::max(1, static_cast<int>(std::ceil(pillar.width_m / spacing)));
    const int n_up = std::max(1, static_cast<int>(std::ceil(pillar.height_m / spacing)));
    const Vec3 c = pillar.center_m;
    for (int k = 0; k <= n_up; ++k) {
      const double z = c.z() + pillar.height_m * k / n_up;
      const bool top = k == n_up;
      for (int u = 0; u <= n_side; ++u) {
        const double s = -half + pillar.width_m * u / n_side;
        // Four faces; on the top layer also fill the roof.
        forest.cloud.emplace_back(Point3f(float(c.x() + s), float(c.y() - half), float(z)));
        forest.cloud.emplace_back(Point3f(float(c.x() + s), float(c.y() + half), float(z)));
        forest.cloud.emplace_back(Point3f(float(c.x() - half), float(c.y() + s), float(z)));
        forest.cloud.emplace_back(Point3f(float(c.x() + half), float(c.y() + s), float(z)));
        if (top) {
          for (int v = 1; v < n_side; ++v) {
            const double r = -half + pillar.width_m * v / n_side;
            forest.cloud.emplace_back(Point3f(float(c.x() + s), float(c.y() + r), float(z)));
          }
        }
      }
    }
  }
  return forest;
}

ForestOptions ForestPointcloudFamily() {
  ForestOptions o;
  o.bounds = {Vec3(0, 0, 0), Vec3(100, 100, 10)};
  o.pillar_count = 600;
  o.min_width_m = 0.6;
  o.max_width_m = 3.2;
  o.min_height_m = 1.0;
  o.max_height_m = 10.0;
  o.surface_spacing_m = 0.2;
  return o;
}

}  // namespace aloft
