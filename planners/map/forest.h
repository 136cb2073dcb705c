// Seeded forest scenarios (DESIGN §7): square pillars standing on the
// ground, sampled as a surface point cloud like a LiDAR map of them.
#pragma once

#include <vector>

#include "planners/common/rng.h"
#include "planners/common/types.h"
#include "planners/map/raw_points.h"

namespace aloft {

// The defaults are DESIGN §7's forest-btraj family (thesis table 4.1).
struct ForestOptions {
  Box bounds{Vec3(0, 0, 0), Vec3(50, 50, 5)};
  int pillar_count = 500;
  double min_width_m = 0.3;
  double max_width_m = 1.6;
  double min_height_m = 1.0;
  double max_height_m = 6.0;  // clipped to the bounds' top
  // Spacing of points on pillar surfaces.
  double surface_spacing_m = 0.2;
  // No pillar comes closer than keep_clear_m to this polyline (a flyable lane
  // for demos and tests); empty for none.
  std::vector<Vec3> keep_clear_path_m;
  double keep_clear_m = 1.5;
};

struct Pillar {
  Vec3 center_m;  // centre of the base
  double width_m;
  double height_m;
};

struct Forest {
  std::vector<Pillar> pillars;
  std::vector<Point3f> cloud;
};

Forest GenerateForest(const ForestOptions& options, Rng& rng);

// DESIGN §7's forest-pointcloud family (thesis tables 5.1-5.2): 100 x 100 x
// 10 m, 600 pillars 0.6-3.2 m wide and 1-10 m tall, surfaces every 0.2 m.
ForestOptions ForestPointcloudFamily();

// True when p lies inside (or on) some pillar. The cloud samples only the
// pillars' surfaces, every surface_spacing_m: a point deep inside a wide
// pillar is far from every point, yet sealed off. Scenario generators that
// want free space test this as well as the distance to the cloud.
bool InsideAnyPillar(const Forest& forest, const Vec3& p_m);

// Horizontal distance from p to the polyline (ignores z: pillars are vertical).
double HorizontalDistanceToPolyline(const Vec3& p, const std::vector<Vec3>& polyline);

}  // namespace aloft
