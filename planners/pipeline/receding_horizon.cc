#include "planners/pipeline/receding_horizon.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"

namespace aloft {

namespace {

constexpr double kArcStep_s = 0.02;

// The point at arc length s along a polyline (clamped to its ends).
Vec3 PointAlong(const std::vector<Vec3>& path, double s_m) {
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    const double length = (path[i + 1] - path[i]).norm();
    if (s_m <= length) return path[i] + (path[i + 1] - path[i]) * (length > 0.0 ? s_m / length : 0.0);
    s_m -= length;
  }
  return path.back();
}

double PathLength(const std::vector<Vec3>& path) {
  double length_m = 0.0;
  for (std::size_t i = 0; i + 1 < path.size(); ++i) length_m += (path[i + 1] - path[i]).norm();
  return length_m;
}

// Arc length of the point of the polyline nearest to p.
double ProjectOnto(const std::vector<Vec3>& path, const Vec3& p) {
  double best_d2 = std::numeric_limits<double>::infinity(), best_s = 0.0, s0 = 0.0;
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    const Vec3 d = path[i + 1] - path[i];
    const double length2 = d.squaredNorm();
    const double u = length2 > 0.0 ? std::clamp((p - path[i]).dot(d) / length2, 0.0, 1.0) : 0.0;
    const double d2 = (path[i] + u * d - p).squaredNorm();
    if (d2 < best_d2) {
      best_d2 = d2;
      best_s = s0 + u * std::sqrt(length2);
    }
    s0 += std::sqrt(length2);
  }
  return best_s;
}

// A table sampled every kArcStep_s of trajectory time, interpolated
// linearly at tau (clamped to its ends; 0 when empty).
double TableAt(const std::vector<double>& table, double tau_s) {
  if (table.empty()) return 0.0;
  const double k = std::clamp(tau_s / kArcStep_s, 0.0, static_cast<double>(table.size() - 1));
  const auto i = static_cast<std::size_t>(std::floor(k));
  if (i + 1 >= table.size()) return table.back();
  return table[i] + (k - static_cast<double>(i)) * (table[i + 1] - table[i]);
}

}  // namespace

const char* ToString(HorizonDecision decision) {
  switch (decision) {
    case HorizonDecision::kFirstPlan: return "FIRST_PLAN";
    case HorizonDecision::kKeep: return "KEEP";
    case HorizonDecision::kExecutionHorizon: return "EXECUTION_HORIZON";
    case HorizonDecision::kCollision: return "COLLISION";
    case HorizonDecision::kClearanceLow: return "CLEARANCE_LOW";
    case HorizonDecision::kGoalReached: return "GOAL_REACHED";
    case HorizonDecision::kRequested: return "REQUESTED";
  }
  return "UNKNOWN";
}

absl::StatusOr<RecedingHorizonPlanner> RecedingHorizonPlanner::Create(std::vector<Vec3> global_path_m,
                                                                      const RecedingHorizonOptions& options) {
  if (global_path_m.empty()) return absl::InvalidArgumentError("receding horizon: empty global path");
  for (const Vec3& p : global_path_m) ALOFT_RETURN_IF_ERROR(CheckFinite("global path point", p));
  if (!(options.planning_horizon_m > 0.0) || !(options.execution_horizon_m > 0.0) ||
      options.execution_horizon_m > options.planning_horizon_m) {
    return absl::InvalidArgumentError("receding horizon: need 0 < execution horizon <= planning horizon");
  }
  if (!(options.target_search_step_m > 0.0) || !(options.collision_check_spacing_m > 0.0)) {
    return absl::InvalidArgumentError("receding horizon: search step and check spacing must be > 0");
  }
  if (!(options.global_check_ahead_m >= 0.0)) {
    return absl::InvalidArgumentError("receding horizon: global_check_ahead_m must be >= 0");
  }
  RecedingHorizonPlanner planner;
  planner.global_path_m_ = std::move(global_path_m);
  planner.options_ = options;
  planner.band_low_m_ = planner.band_high_m_ = planner.global_path_m_.front().z();
  for (const Vec3& q : planner.global_path_m_) {
    planner.band_low_m_ = std::min(planner.band_low_m_, q.z() - options.altitude_band_m);
    planner.band_high_m_ = std::max(planner.band_high_m_, q.z() + options.altitude_band_m);
  }
  return planner;
}

std::optional<Vec3> RecedingHorizonPlanner::LocalTarget(const Vec3& p_m,
                                                        const std::function<double(const Vec3&)>& clearance_m,
                                                        double planning_horizon_m,
                                                        const std::optional<Box>& bounds) const {
  const double horizon_m = planning_horizon_m > 0.0 ? planning_horizon_m : options_.planning_horizon_m;
  const double s = ProjectOnto(global_path_m_, p_m) + horizon_m;
  Vec3 target = PointAlong(global_path_m_, s);
  if (bounds) target = target.cwiseMax(bounds->min_m).cwiseMin(bounds->max_m);
  const double need = options_.target_clearance_m;
  auto usable = [&](const Vec3& q) { return (!bounds || bounds->Contains(q)) && clearance_m(q) >= need; };
  if (usable(target)) return target;
  // Nearest free point on spheres of growing radius (26 directions each);
  // among one sphere's, the one nearest to the goal.
  const Vec3& goal = global_path_m_.back();
  for (double r = options_.target_search_step_m; r <= options_.target_search_radius_m + 1e-9;
       r += options_.target_search_step_m) {
    std::optional<Vec3> best;
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          if (dx == 0 && dy == 0 && dz == 0) continue;
          const Vec3 q = target + r * Vec3(dx, dy, dz).normalized();
          if (!usable(q)) continue;
          if (!best || (q - goal).norm() < (*best - goal).norm()) best = q;
        }
      }
    }
    if (best) return best;
  }
  return std::nullopt;
}

std::optional<Box> RecedingHorizonPlanner::LocalBounds(const Vec3& p_m) const {
  if (!(options_.altitude_band_m > 0.0)) return options_.local.bounds;
  Box box = options_.local.bounds.value_or(Box{Vec3::Constant(-std::numeric_limits<double>::infinity()),
                                               Vec3::Constant(std::numeric_limits<double>::infinity())});
  box.min_m.z() = std::max(box.min_m.z(), std::min(band_low_m_, p_m.z()));
  box.max_m.z() = std::min(box.max_m.z(), std::max(band_high_m_, p_m.z()));
  return box;
}

std::string RecedingHorizonPlanner::RefreshGlobalPath(const Vec3& p_m, const EsdfMap& esdf,
                                                      const std::function<double(const Vec3&)>& clearance_m,
                                                      const StopCondition& stop) {
  if (!(options_.global_check_ahead_m > 0.0)) return "";
  const double length_m = PathLength(global_path_m_);
  const double from_m = ProjectOnto(global_path_m_, p_m);
  const double to_m = std::min(length_m, from_m + options_.global_check_ahead_m);
  std::optional<Vec3> blocked;
  for (double s = from_m;; s = std::min(to_m, s + options_.collision_check_spacing_m)) {
    const Vec3 q = PointAlong(global_path_m_, s);
    if (clearance_m(q) < 0.0) {
      blocked = q;
      break;
    }
    if (s >= to_m) break;
  }
  if (!blocked) return "";
  const Vec3 goal = global_path_m_.back();
  GridSearchOptions so = options_.local.search;
  so.max_speed_mps = options_.local.limits.max_speed_mps;
  so.stop = stop;
  std::string why = absl::StrFormat("global path blocked at (%.2f, %.2f, %.2f)", blocked->x(), blocked->y(), blocked->z());
  const std::optional<Box> band = LocalBounds(p_m);
  for (int pass = 0; pass < (options_.altitude_band_m > 0.0 ? 2 : 1); ++pass) {
    so.bounds = pass == 0 ? band : options_.local.bounds;
    absl::StatusOr<ShortestGridPath> searched = SearchShortestGridPath(esdf, p_m, goal, so);
    if (!searched.ok()) return why + ", no search: " + std::string(searched.status().message());
    if (searched->search.status == GridSearchStatus::kReached && searched->corners.size() >= 2) {
      global_path_m_ = std::move(searched->corners);
      ++global_plans_;
      return absl::StrFormat("%s, searched again: %d corners, %.1f m%s", why, global_path_m_.size(),
                             PathLength(global_path_m_), pass == 0 ? "" : " outside the altitude band");
    }
    if (stop.ShouldStop()) break;
  }
  return why + ", kept: no way to the goal on the map as known";
}

double RecedingHorizonPlanner::ArcLengthAt(double tau_s) const { return TableAt(arc_table_m_, tau_s); }

void RecedingHorizonPlanner::RecordClearance(const std::function<double(const Vec3&)>& clearance_m) {
  const double duration = trajectory_.Duration();
  const auto n = static_cast<std::size_t>(std::ceil(duration / kArcStep_s));
  clearance_table_m_.resize(n + 1);
  for (std::size_t k = 0; k <= n; ++k) {
    clearance_table_m_[k] = clearance_m(trajectory_.Evaluate(std::min(duration, static_cast<double>(k) * kArcStep_s)));
  }
}

absl::StatusOr<HorizonStep> RecedingHorizonPlanner::Update(double t_s, const State& current, const EsdfMap& esdf,
                                                           ObstacleDistance& distance,
                                                           const std::function<double(const Vec3&)>& clearance_m,
                                                           const StopCondition& stop) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("current state", current));
  ALOFT_RETURN_IF_ERROR(CheckFinite("time", t_s));
  HorizonStep step;
  const Vec3& goal = global_path_m_.back();
  if ((current.position_m - goal).norm() <= options_.goal_tolerance_m) {
    step.decision = HorizonDecision::kGoalReached;
    step.reason = "at the goal";
    return step;
  }
  if (!has_trajectory()) {
    step.decision = HorizonDecision::kFirstPlan;
    step.reason = "no trajectory yet";
  } else {
    const double tau = t_s - start_s_;
    const double flown = ArcLengthAt(tau);
    const double duration = trajectory_.Duration();
    const bool ends_at_goal = (trajectory_.Evaluate(duration) - goal).norm() <= options_.goal_tolerance_m;
    if (flown >= options_.execution_horizon_m || (tau >= duration && !ends_at_goal)) {
      step.decision = HorizonDecision::kExecutionHorizon;
      step.reason = absl::StrFormat("%.2f m of the execution horizon flown", flown);
    } else {
      // Everything still to fly against the updated map, not only the
      // execution horizon: the vehicle flies this trajectory to its end
      // (at rest) unless a later plan replaces it, and a later plan can
      // fail. Samples every collision_check_spacing_m of arc: a trigger for
      // replanning, not a certificate (each new plan is verified).
      const double ahead_m = ArcLengthAt(duration) - flown;
      const int n = std::max(1, static_cast<int>(std::ceil(ahead_m / options_.collision_check_spacing_m)));
      const double margin = options_.local.safety_margin_m;
      // The lowest clearance on all of the rest, and on its next
      // early_replan_ahead_m of arc.
      struct Lowest {
        double clearance_m = std::numeric_limits<double>::infinity();
        Vec3 at_m = Vec3::Zero();
        double ahead_s = 0.0;
        std::string Where() const {
          return absl::StrFormat("clearance %.3f m at (%.2f, %.2f, %.2f), %.2f s ahead", clearance_m, at_m.x(),
                                 at_m.y(), at_m.z(), ahead_s);
        }
      } all, near;
      for (int k = 0; k <= n && tau < duration; ++k) {
        const double tk = tau + (duration - tau) * k / n;
        const Vec3 p = trajectory_.Evaluate(tk);
        const double c = clearance_m(p);
        if (c < all.clearance_m) all = {c, p, tk - tau};
        // An early replan needs the clearance to have dropped here since
        // the reference was taken (not a stretch that was always tight).
        if (c < near.clearance_m && ArcLengthAt(tk) - flown <= options_.early_replan_ahead_m &&
            c < TableAt(clearance_table_m_, tk) - options_.early_replan_drop_m) {
          near = {c, p, tk - tau};
        }
        if (c < margin) break;
      }
      if (all.clearance_m < margin) {
        step.decision = HorizonDecision::kCollision;
        step.reason = all.Where();
      } else if (near.clearance_m < options_.early_replan_clearance_m) {
        step.decision = HorizonDecision::kClearanceLow;
        step.reason = absl::StrFormat("%s (%.3f m when planned)", near.Where(),
                                      TableAt(clearance_table_m_, tau + near.ahead_s));
      } else {
        step.decision = HorizonDecision::kKeep;
        return step;
      }
    }
  }

  PlanNow(t_s, current, esdf, distance, clearance_m, stop, 0.0, step);
  if (step.decision == HorizonDecision::kClearanceLow && !(step.plan && step.plan->outcome == Outcome::kSuccess)) {
    // The early plan failed; the current trajectory is still clear by the
    // margin and stays. Its clearance as now known is the new reference,
    // so that only a further drop asks again.
    RecordClearance(clearance_m);
    step.decision = HorizonDecision::kKeep;
    step.reason += "; the current trajectory stays";
  }
  return step;
}

absl::StatusOr<HorizonStep> RecedingHorizonPlanner::Replan(double t_s, const State& current, const EsdfMap& esdf,
                                                           ObstacleDistance& distance,
                                                           const std::function<double(const Vec3&)>& clearance_m,
                                                           const StopCondition& stop, double planning_horizon_m) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("current state", current));
  ALOFT_RETURN_IF_ERROR(CheckFinite("time", t_s));
  ALOFT_RETURN_IF_ERROR(CheckFinite("planning horizon", planning_horizon_m));
  HorizonStep step;
  step.decision = HorizonDecision::kRequested;
  step.reason = "requested";
  PlanNow(t_s, current, esdf, distance, clearance_m, stop, planning_horizon_m, step);
  return step;
}

void RecedingHorizonPlanner::PlanNow(double t_s, const State& current, const EsdfMap& esdf, ObstacleDistance& distance,
                                     const std::function<double(const Vec3&)>& clearance_m, const StopCondition& stop,
                                     double planning_horizon_m, HorizonStep& step) {
  absl::StatusOr<PlanResult> plan = absl::FailedPreconditionError("no free local target near the global path");
  // A plan to the local target within `bounds`; false when there is no
  // target.
  auto plan_within = [&](const std::optional<Box>& bounds) {
    const std::optional<Vec3> target = LocalTarget(current.position_m, clearance_m, planning_horizon_m, bounds);
    if (!target) return false;
    step.local_target_m = *target;
    if (local_planner_) {
      plan = local_planner_(current, *target, bounds, stop);
      return true;
    }
    GradientPlannerOptions local = options_.local;
    local.bounds = bounds;
    local.stop = stop;
    local.clearance_m = clearance_m;
    State goal_state;
    goal_state.position_m = *target;
    auto gradient = PlanGradient({current, goal_state, {}}, &esdf, distance, local);
    if (gradient.ok()) {
      plan = std::move(gradient->result);
    } else {
      plan = gradient.status();
    }
    return true;
  };
  const std::string global = RefreshGlobalPath(current.position_m, esdf, clearance_m, stop);
  if (!global.empty()) step.reason += "; " + global;
  const std::optional<Box> band = LocalBounds(current.position_m);
  bool targeted = plan_within(band);
  const bool at_rest = current.velocity_mps.norm() <= options_.band_release_speed_mps;
  if (options_.altitude_band_m > 0.0 && at_rest && !stop.ShouldStop() &&
      !(targeted && plan.ok() && plan->outcome == Outcome::kSuccess)) {
    // At rest with no way in the band (a wall of pillars across it, say):
    // the whole volume, slowly, rather than hovering for ever.
    const std::string banded = !targeted ? "no free local target" : !plan.ok() ? std::string(plan.status().message())
                                                                               : plan->reason;
    if (plan_within(options_.local.bounds)) {
      targeted = true;
      step.reason += "; outside the altitude band (in it: " + banded + ")";
    }
  }
  if (!targeted && !plan.ok()) {
    step.reason += "; no free local target near the global path";
    return;
  }
  if (!plan.ok()) {
    step.reason += "; local planner: " + std::string(plan.status().message());
    return;
  }
  ++plans_;
  if (plan->outcome == Outcome::kSuccess) {
    trajectory_ = plan->trajectory;
    start_s_ = t_s;
    arc_table_m_.clear();
    const double duration = trajectory_.Duration();
    const int n = static_cast<int>(std::ceil(duration / kArcStep_s));
    double s = 0.0;
    Vec3 prev = trajectory_.Evaluate(0.0);
    arc_table_m_.push_back(0.0);
    for (int k = 1; k <= n; ++k) {
      const Vec3 p = trajectory_.Evaluate(std::min(duration, k * kArcStep_s));
      s += (p - prev).norm();
      prev = p;
      arc_table_m_.push_back(s);
    }
    RecordClearance(clearance_m);
  }
  step.plan = std::move(*plan);
}

}  // namespace aloft
