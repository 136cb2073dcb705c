// Convex regions that corridors are made of: boxes (ch. 4), spheres (ch. 5)
// and H-polytopes (ch. 7). Boxes are stored as polytopes.
#pragma once

#include <variant>
#include <vector>

#include <Eigen/Core>

#include "planners/common/types.h"

namespace aloft {

// { p : normals.row(i) . p <= offsets_m(i) }.
struct Polytope {
  Eigen::Matrix<double, Eigen::Dynamic, 3> normals;
  Eigen::VectorXd offsets_m;

  static Polytope FromBox(const Box& box) {
    Polytope p;
    p.normals = Eigen::Matrix<double, Eigen::Dynamic, 3>::Zero(6, 3);
    p.offsets_m.resize(6);
    for (int axis = 0; axis < 3; ++axis) {
      p.normals(2 * axis, axis) = 1.0;
      p.offsets_m(2 * axis) = box.max_m[axis];
      p.normals(2 * axis + 1, axis) = -1.0;
      p.offsets_m(2 * axis + 1) = -box.min_m[axis];
    }
    return p;
  }
};

struct Sphere {
  Vec3 center_m = Vec3::Zero();
  double radius_m = 0.0;
};

using Region = std::variant<Polytope, Sphere>;

}  // namespace aloft
