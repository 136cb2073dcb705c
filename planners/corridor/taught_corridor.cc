#include "planners/corridor/taught_corridor.h"

#include <algorithm>
#include <cmath>

#include "planners/common/status.h"

namespace aloft {

bool PolytopeHolds(const Polytope& polytope, const Vec3& p_m, double tolerance_m) {
  return polytope.normals.rows() == 0 || (polytope.normals * p_m - polytope.offsets_m).maxCoeff() <= tolerance_m;
}

std::vector<Vec3> SamplePolyline(const std::vector<Vec3>& points, double spacing_m) {
  std::vector<Vec3> out;
  if (points.empty()) return out;
  out.push_back(points.front());
  for (std::size_t k = 1; k < points.size(); ++k) {
    const Vec3 a = points[k - 1], b = points[k];
    const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / spacing_m)));
    for (int i = 1; i <= steps; ++i) out.push_back(a + (b - a) * (static_cast<double>(i) / steps));
  }
  return out;
}

const char* ToString(TeachStep step) {
  switch (step) {
    case TeachStep::kInside: return "inside";
    case TeachStep::kPushed: return "pushed";
    case TeachStep::kPopped: return "popped";
  }
  return "unknown";
}

absl::StatusOr<TeachStep> TaughtCorridor::Add(const EsdfMap& esdf, const Vec3& pose_m) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("pose_m", pose_m));
  const std::size_t n = polytopes_.size();
  TeachStep step = TeachStep::kPushed;
  if (n > 0 && PolytopeHolds(polytopes_.back().polytope, pose_m)) {
    step = TeachStep::kInside;
  } else if (n > 1 && PolytopeHolds(polytopes_[n - 2].polytope, pose_m)) {  // a loop (Alg. 10, line 8)
    polytopes_.pop_back();
    step = TeachStep::kPopped;
  } else {
    ALOFT_ASSIGN_OR_RETURN(ConvexCluster cluster, InflateConvexCluster(esdf, pose_m, options_));
    polytopes_.push_back(std::move(cluster));
  }
  ++poses_;
  last_pose_m_ = pose_m;
  return step;
}

}  // namespace aloft
