#include "planners/pipeline/receding_horizon.h"

#include <cmath>
#include <memory>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "planners/map/kd_tree.h"
#include "tests/planners/forest_scene.h"

namespace aloft {
namespace {

constexpr double kRadius = 0.2;
constexpr double kSensorRange = 5.0;

// What the vehicle has seen so far: points revealed within sensor range,
// their kd-tree and an ESDF fed with them incrementally.
class KnownMap {
 public:
  KnownMap(const std::vector<Point3f>& world, const EsdfOptions& esdf_options)
      : world_(world), revealed_(world.size(), 0), esdf_(*EsdfMap::Create(esdf_options, Vec3::Zero())) {
    esdf_.Rebuild();
  }
  // Reveals the world's points within range of p; true when any was new.
  bool Sense(const Vec3& p) {
    std::vector<Point3f> fresh;
    for (std::size_t i = 0; i < world_.size(); ++i) {
      if (!revealed_[i] && (world_[i].cast<double>() - p).norm() <= kSensorRange) {
        revealed_[i] = 1;
        fresh.push_back(world_[i]);
      }
    }
    if (fresh.empty()) return false;
    known_.insert(known_.end(), fresh.begin(), fresh.end());
    tree_.Build(known_);
    esdf_.InsertHits(fresh);
    esdf_.Update();
    return true;
  }
  void Add(const std::vector<Point3f>& points) {
    known_.insert(known_.end(), points.begin(), points.end());
    tree_.Build(known_);
    esdf_.InsertHits(points);
    esdf_.Update();
  }
  double Clearance(const Vec3& p) const { return tree_.NearestDistance(p) - kRadius; }
  std::function<double(const Vec3&)> ClearanceFunction() const {
    return [this](const Vec3& p) { return Clearance(p); };
  }
  std::unique_ptr<PointCloudDistance> Distance() const {
    PointCloudDistanceOptions po;
    po.robot_radius_m = kRadius;
    return std::make_unique<PointCloudDistance>(tree_, po);
  }
  const EsdfMap& esdf() const { return esdf_; }

 private:
  const std::vector<Point3f>& world_;
  std::vector<std::uint8_t> revealed_;
  std::vector<Point3f> known_;
  KdTree tree_;
  EsdfMap esdf_;
};

RecedingHorizonOptions Options() {
  RecedingHorizonOptions o;
  o.local.limits = {2.0, 2.0, 0.0};
  o.local.search.robot_radius_m = kRadius;
  return o;
}

State StateOf(const RecedingHorizonPlanner& planner, double t_s) {
  const PiecewisePolynomial& traj = planner.trajectory();
  const double tau = std::clamp(t_s - planner.trajectory_start_s(), 0.0, traj.Duration());
  State s = traj.StateAt(tau);
  if (tau >= traj.Duration()) s.velocity_mps = s.acceleration_mps2 = s.jerk_mps3 = Vec3::Zero();
  return s;
}

TEST(RecedingHorizonTest, FliesThroughAnUnknownForestSeeingFiveMetresAhead) {
  for (const std::uint64_t seed : {1, 2}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const testing::ForestScene world = testing::MakeForestScene(Vec3(20, 20, 5), 120, 0.0, seed, 0.1);
    const KdTree world_tree(world.forest.cloud);
    auto free_near = [&](Vec3 p) {
      while (world_tree.NearestDistance(p) - kRadius < 0.6) p.y() += 0.2;
      return p;
    };
    const Vec3 start = free_near(Vec3(1, 10, 1.5));
    const Vec3 goal = free_near(Vec3(19, 10, 1.5));
    KnownMap known(world.forest.cloud, world.esdf.options());
    // Nothing is known yet: the global path is the straight line (unknown
    // space is free for the global path, §3.3.3).
    auto planner = RecedingHorizonPlanner::Create({start, goal}, Options());
    ASSERT_TRUE(planner.ok());
    State current;
    current.position_m = start;
    double worst_world_clearance = 1e9;
    int collisions = 0, horizons = 0;
    bool reached = false;
    double reached_s = 0.0;
    for (double t = 0.0; t < 120.0; t += 0.1) {
      if (planner->has_trajectory()) current = StateOf(*planner, t);
      // The flown stretch since the last step, against the whole world.
      if (planner->has_trajectory()) {
        for (int k = 0; k <= 5; ++k) {
          const State s = StateOf(*planner, t - 0.1 + 0.02 * k);
          worst_world_clearance = std::min(worst_world_clearance, world_tree.NearestDistance(s.position_m) - kRadius);
        }
      }
      known.Sense(current.position_m);
      const auto distance = known.Distance();
      auto step = planner->Update(t, current, known.esdf(), *distance, known.ClearanceFunction(), StopCondition());
      ASSERT_TRUE(step.ok()) << step.status();
      if (step->decision == HorizonDecision::kGoalReached) {
        reached = true;
        reached_s = t;
        break;
      }
      if (step->decision == HorizonDecision::kCollision) ++collisions;
      if (step->decision == HorizonDecision::kExecutionHorizon) ++horizons;
      if (getenv("ALOFT_RH_DEBUG") && (step->plan || !step->reason.empty()) && step->decision != HorizonDecision::kKeep) {
        std::printf("t %.1f %s: %s -> %s\n", t, ToString(step->decision), step->reason.c_str(),
                    step->plan ? (std::string(ToString(step->plan->outcome)) + " " + step->plan->reason).c_str() : "-");
      }
      if (step->plan) {
        // Every plan it flies was verified against the map known then.
        if (step->plan->outcome == Outcome::kSuccess) {
          EXPECT_TRUE(step->plan->verification.passed);
          EXPECT_LT((step->plan->trajectory.Evaluate(0.0) - current.position_m).norm(), 1e-9);
        }
      }
    }
    EXPECT_TRUE(reached) << "at " << current.position_m.transpose();
    EXPECT_GE(worst_world_clearance, 0.0);
    EXPECT_GE(horizons, 3);  // 18 m in 2 m execution horizons
    EXPECT_GE(planner->plans(), 4);
    // Each local plan starts from the vehicle in motion and is timed on one
    // profile at 0.8 of the 2 m/s limit, so the vehicle does not stop at
    // every execution horizon: 18 m at a mean of at least 1.2 m/s.
    const double mean_speed_mps = (goal - start).norm() / reached_s;
    EXPECT_GE(mean_speed_mps, 1.2);
    std::printf("seed %d: %d plans, %d early (collision), worst clearance %.3f m, %.1f s (%.2f m/s straight-line)\n",
                static_cast<int>(seed), planner->plans(), collisions, worst_world_clearance, reached_s,
                mean_speed_mps);
  }
}

// A grid of the given voxel counts at 0.1 m from the origin.
EsdfOptions Grid(const Index3& dims) {
  EsdfOptions eo;
  eo.dims = dims;
  eo.resolution_m = 0.1;
  return eo;
}

// An open 10 x 6 x 4 m map at 0.1 m (one far point, so the tree is not
// empty) and a mission across it from (1, 3, 2) to (9, 3, 2).
struct OpenMission {
  OpenMission() : known(nothing, Grid(Index3(100, 60, 40))), planner(*RecedingHorizonPlanner::Create({Vec3(1, 3, 2), Vec3(9, 3, 2)},
                                                                                  Options())) {
    known.Add({Point3f(9.5f, 5.5f, 3.5f)});
  }
  // The first plan made and flying: true when it gave a trajectory.
  bool Flying() { return FirstPlan().ok() && planner.has_trajectory(); }
  // The first plan, from rest at the mission's start.
  absl::StatusOr<HorizonStep> FirstPlan() {
    State start;
    start.position_m = Vec3(1, 3, 2);
    auto distance = known.Distance();
    return planner.Update(0.0, start, known.esdf(), *distance, known.ClearanceFunction(), StopCondition());
  }
  const std::vector<Point3f> nothing;
  KnownMap known;
  RecedingHorizonPlanner planner;
};

TEST(RecedingHorizonTest, AnObstacleOnTheExecutedPartTriggersAnImmediateReplan) {
  OpenMission mission;
  KnownMap& known = mission.known;
  RecedingHorizonPlanner* planner = &mission.planner;
  auto first = mission.FirstPlan();
  ASSERT_TRUE(first.ok());
  ASSERT_EQ(first->decision, HorizonDecision::kFirstPlan);
  ASSERT_TRUE(planner->has_trajectory());
  State current;
  auto distance = known.Distance();
  // Nothing changed: the trajectory is kept.
  current = StateOf(*planner, 0.5);
  auto keep = planner->Update(0.5, current, known.esdf(), *distance, known.ClearanceFunction(), StopCondition());
  ASSERT_TRUE(keep.ok());
  EXPECT_EQ(keep->decision, HorizonDecision::kKeep);
  EXPECT_FALSE(keep->plan.has_value());
  // A wall appears 1 m ahead of the vehicle, across the path.
  const Vec3 ahead = current.position_m + Vec3(1.0, 0, 0);
  std::vector<Point3f> wall;
  for (double y = 2.0; y <= 4.0; y += 0.05) {
    for (double z = 1.0; z <= 3.0; z += 0.05) wall.emplace_back(static_cast<float>(ahead.x()), static_cast<float>(y), static_cast<float>(z));
  }
  known.Add(wall);
  distance = known.Distance();
  auto replan = planner->Update(0.5, current, known.esdf(), *distance, known.ClearanceFunction(), StopCondition());
  ASSERT_TRUE(replan.ok()) << replan.status();
  EXPECT_EQ(replan->decision, HorizonDecision::kCollision) << replan->reason;
  ASSERT_TRUE(replan->plan.has_value());
  ASSERT_EQ(replan->plan->outcome, Outcome::kSuccess) << replan->plan->reason;
  EXPECT_GE(replan->plan->verification.min_clearance_m, Options().local.safety_margin_m);
  EXPECT_EQ(planner->trajectory_start_s(), 0.5);
}

TEST(RecedingHorizonTest, AWallOnTheTrajectoryBeyondTheExecutionHorizonTriggersAReplan) {
  // The wall crosses the current trajectory 3 m ahead of the vehicle, past
  // the 2 m execution horizon: still a collision, planned around at once.
  OpenMission mission;
  ASSERT_TRUE(mission.Flying());
  KnownMap& known = mission.known;
  RecedingHorizonPlanner* planner = &mission.planner;
  const State current = StateOf(*planner, 0.3);
  // The trajectory's point 3 m of arc ahead (it runs 5 m to its target).
  const PiecewisePolynomial& traj = planner->trajectory();
  double s = 0.0, t_hit = 0.0;
  Vec3 prev = current.position_m;
  for (double t = 0.3; t <= traj.Duration(); t += 1e-3) {
    s += (traj.Evaluate(t) - prev).norm();
    prev = traj.Evaluate(t);
    if (s >= 3.0) {
      t_hit = t;
      break;
    }
  }
  ASSERT_GT(t_hit, 0.0) << "the trajectory is shorter than 3 m";
  const Vec3 hit = traj.Evaluate(t_hit);
  std::vector<Point3f> wall;  // a thin wall through that point, across the path
  for (double y = hit.y() - 1.0; y <= hit.y() + 1.0; y += 0.05) {
    for (double z = hit.z() - 1.0; z <= hit.z() + 1.0; z += 0.05) {
      wall.emplace_back(static_cast<float>(hit.x() + 0.002), static_cast<float>(y), static_cast<float>(z));
    }
  }
  known.Add(wall);
  auto distance = known.Distance();
  auto step = planner->Update(0.3, current, known.esdf(), *distance, known.ClearanceFunction(), StopCondition());
  ASSERT_TRUE(step.ok()) << step.status();
  EXPECT_EQ(step->decision, HorizonDecision::kCollision) << step->reason;
  ASSERT_TRUE(step->plan.has_value());
}

// A post comes into view beside the trajectory, 3 m ahead: the rest of
// the trajectory is still clear by the margin, but closer to the map than
// it was planned on. The first time, the early plan is stopped at once
// (an expired budget): the trajectory stays (KEEP) and the same map does
// not ask again; the post seen closer (a further drop) asks again, and
// that plan flies.
TEST(RecedingHorizonTest, APostComingIntoViewBesideTheTrajectoryReplansEarly) {
  OpenMission mission;
  ASSERT_TRUE(mission.Flying());
  KnownMap& known = mission.known;
  RecedingHorizonPlanner* planner = &mission.planner;
  const State current = StateOf(*planner, 0.3);
  const Vec3 beside = planner->trajectory().Evaluate(planner->trajectory().Duration() * 0.6);
  auto post = [&](double clearance_m) {
    std::vector<Point3f> points;
    const double y = beside.y() + kRadius + clearance_m;
    for (double z = beside.z() - 1.0; z <= beside.z() + 1.0; z += 0.05) {
      points.emplace_back(static_cast<float>(beside.x()), static_cast<float>(y), static_cast<float>(z));
    }
    return points;
  };
  known.Add(post(0.25));
  auto distance = known.Distance();
  auto stopped = planner->Update(0.3, current, known.esdf(), *distance, known.ClearanceFunction(),
                                 StopCondition::Timeout(std::chrono::nanoseconds(0)));
  ASSERT_TRUE(stopped.ok()) << stopped.status();
  EXPECT_EQ(stopped->decision, HorizonDecision::kKeep) << stopped->reason;
  ASSERT_TRUE(stopped->plan.has_value());  // it did try
  EXPECT_NE(stopped->plan->outcome, Outcome::kSuccess);
  EXPECT_EQ(planner->trajectory_start_s(), 0.0);  // the first trajectory stays
  EXPECT_THAT(stopped->reason, ::testing::HasSubstr("clearance 0.2"));
  // The same map: nothing new to ask about.
  auto same = planner->Update(0.35, StateOf(*planner, 0.35), known.esdf(), *distance, known.ClearanceFunction(),
                              StopCondition());
  ASSERT_TRUE(same.ok());
  EXPECT_EQ(same->decision, HorizonDecision::kKeep);
  EXPECT_FALSE(same->plan.has_value());
  // Closer (0.15 m, still above the 0.1 m margin): planned, and flown.
  known.Add(post(0.15));
  distance = known.Distance();
  auto early = planner->Update(0.4, StateOf(*planner, 0.4), known.esdf(), *distance, known.ClearanceFunction(),
                               StopCondition());
  ASSERT_TRUE(early.ok());
  EXPECT_EQ(early->decision, HorizonDecision::kClearanceLow) << early->reason;
  ASSERT_TRUE(early->plan.has_value());
  ASSERT_EQ(early->plan->outcome, Outcome::kSuccess) << early->plan->reason;
  EXPECT_EQ(planner->trajectory_start_s(), 0.4);
  // The new plan keeps away from the post (the collision cost), further
  // than the old trajectory came.
  EXPECT_GT(early->plan->verification.min_clearance_m, 0.15);
}

// Local plans keep to the altitude band around the global path: the
// target and the whole trajectory, even where a wall below the band
// would be shortest to pass over.
TEST(RecedingHorizonTest, LocalPlansKeepToTheAltitudeBand) {
  OpenMission mission;
  KnownMap& known = mission.known;
  // A wall across the path from the floor to 2.8 m, open on one side
  // (y > 4.5; the mission flies at y = 3, z = 2, and the band is 1 m to
  // each side): over the top (1.1 m up) is shorter than around (1.8 m
  // aside) but out of the band.
  std::vector<Point3f> wall;  // 0.6 m thick, filled
  for (double x = 3.7; x <= 4.3 + 1e-9; x += 0.05) {
    for (double y = 0.0; y <= 4.5; y += 0.05) {
      for (double z = 0.0; z <= 2.8; z += 0.05) {
        wall.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
      }
    }
  }
  known.Add(wall);
  auto step = mission.FirstPlan();
  ASSERT_TRUE(step.ok()) << step.status();
  ASSERT_TRUE(step->plan.has_value()) << step->reason;
  ASSERT_EQ(step->plan->outcome, Outcome::kSuccess)
      << ToString(step->plan->outcome) << ": " << step->plan->reason << " target " << step->local_target_m.transpose();
  EXPECT_LE(step->local_target_m.z(), 3.0 + 1e-9);
  EXPECT_TRUE(step->plan->verification.bounds_checked);
  const PiecewisePolynomial& t = step->plan->trajectory;
  for (double s = 0.0; s <= t.Duration(); s += 0.01) EXPECT_LE(t.Evaluate(s).z(), 3.0 + 1e-6);
  // Unbounded, the same first plan goes over.
  RecedingHorizonOptions unbounded = Options();
  unbounded.altitude_band_m = 0.0;
  auto free_planner = RecedingHorizonPlanner::Create({Vec3(1, 3, 2), Vec3(9, 3, 2)}, unbounded);
  ASSERT_TRUE(free_planner.ok());
  State start;
  start.position_m = Vec3(1, 3, 2);
  auto distance = known.Distance();
  auto over = free_planner->Update(0.0, start, known.esdf(), *distance, known.ClearanceFunction(), StopCondition());
  ASSERT_TRUE(over.ok());
  ASSERT_TRUE(over->plan.has_value());
  ASSERT_EQ(over->plan->outcome, Outcome::kSuccess) << over->plan->reason;
  double top_m = 0.0;
  for (double s = 0.0; s <= over->plan->trajectory.Duration(); s += 0.01) {
    top_m = std::max(top_m, over->plan->trajectory.Evaluate(s).z());
  }
  EXPECT_GT(top_m, 3.0);
}

// A wall across the whole width up to 2.8 m: no way in the band. A
// vehicle in motion gets no plan (it brakes along its trajectory); at rest
// it plans in the whole volume, over the wall, rather than hover for ever.
TEST(RecedingHorizonTest, AVehicleAtRestWithNoWayInTheBandLeavesIt) {
  OpenMission mission;
  KnownMap& known = mission.known;
  std::vector<Point3f> wall;  // 0.6 m thick, filled, y from 0 to 6
  for (double x = 3.7; x <= 4.3 + 1e-9; x += 0.05) {
    for (double y = 0.0; y <= 6.0 + 1e-9; y += 0.05) {
      for (double z = 0.0; z <= 2.8; z += 0.05) {
        wall.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
      }
    }
  }
  known.Add(wall);
  auto distance = known.Distance();
  State moving;
  moving.position_m = Vec3(1, 3, 2);
  moving.velocity_mps = Vec3(1.0, 0, 0);
  auto in_motion = mission.planner.Update(0.0, moving, known.esdf(), *distance, known.ClearanceFunction(),
                                          StopCondition());
  ASSERT_TRUE(in_motion.ok()) << in_motion.status();
  EXPECT_FALSE(in_motion->plan && in_motion->plan->outcome == Outcome::kSuccess) << in_motion->reason;
  EXPECT_FALSE(mission.planner.has_trajectory());
  auto at_rest = mission.FirstPlan();
  ASSERT_TRUE(at_rest.ok()) << at_rest.status();
  ASSERT_TRUE(at_rest->plan.has_value()) << at_rest->reason;
  ASSERT_EQ(at_rest->plan->outcome, Outcome::kSuccess) << at_rest->plan->reason;
  EXPECT_THAT(at_rest->reason, ::testing::HasSubstr("outside the altitude band"));
  double top_m = 0.0;
  for (double s = 0.0; s <= at_rest->plan->trajectory.Duration(); s += 0.01) {
    top_m = std::max(top_m, at_rest->plan->trajectory.Evaluate(s).z());
  }
  EXPECT_GT(top_m, 3.0);
}

// A cup of walls open toward the start, the straight line to the goal
// running into it (20 x 12 x 4 m at 0.1 m; walls full height): its back at
// x = 8 m for y in [2, 10] m, its sides at y = 2 and 10 m from x = 4 m.
struct CupMission {
  static bool InCup(const Vec3& p) { return p.x() > 4.0 && p.x() < 8.0 && p.y() > 2.0 && p.y() < 10.0; }
  explicit CupMission(const RecedingHorizonOptions& options)
      : known(nothing, Grid(Index3(200, 120, 40))), planner(*RecedingHorizonPlanner::Create({start, goal}, options)) {
    std::vector<Point3f> cup;
    for (double z = 0.0; z <= 4.0 + 1e-9; z += 0.05) {
      for (double y = 2.0; y <= 10.0 + 1e-9; y += 0.05) cup.emplace_back(8.0f, static_cast<float>(y), static_cast<float>(z));
      for (double x = 4.0; x < 8.0; x += 0.05) {
        cup.emplace_back(static_cast<float>(x), 2.0f, static_cast<float>(z));
        cup.emplace_back(static_cast<float>(x), 10.0f, static_cast<float>(z));
      }
    }
    known.Add(cup);
  }
  absl::StatusOr<HorizonStep> Step(double t_s, const State& current) {
    auto distance = known.Distance();
    return planner.Update(t_s, current, known.esdf(), *distance, known.ClearanceFunction(), StopCondition());
  }
  const Vec3 start = Vec3(1, 6, 2), goal = Vec3(19, 6, 2);
  const std::vector<Point3f> nothing;
  KnownMap known;
  RecedingHorizonPlanner planner;
};

// The straight line runs into the cup: before the first local plan the
// global path is searched again on the map as known, around the cup, and
// the local target lies on it; the mission flies to the goal without
// entering the cup, and the path, clear from then on, is not searched
// again. Without the search the first local target lies in the cup.
TEST(RecedingHorizonTest, AGlobalPathTheMapBlocksIsSearchedAgain) {
  CupMission mission(Options());
  State current;
  current.position_m = mission.start;
  auto first = mission.Step(0.0, current);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_THAT(first->reason, ::testing::HasSubstr("global path blocked at (7.8"));
  EXPECT_THAT(first->reason, ::testing::HasSubstr("searched again"));
  EXPECT_EQ(mission.planner.global_plans(), 1);
  const std::vector<Vec3>& global = mission.planner.global_path_m();
  ASSERT_GE(global.size(), 3u);
  EXPECT_EQ(global.front(), mission.start);
  EXPECT_EQ(global.back(), mission.goal);
  double length_m = 0.0;
  for (std::size_t i = 0; i + 1 < global.size(); ++i) {
    length_m += (global[i + 1] - global[i]).norm();
    for (double u = 0.0; u <= 1.0; u += 0.01) {
      const Vec3 p = global[i] + u * (global[i + 1] - global[i]);
      EXPECT_GE(mission.known.Clearance(p), 0.0) << p.transpose();
      EXPECT_FALSE(CupMission::InCup(p)) << p.transpose();
    }
  }
  // Around a side of the cup (y = 2 or 10 m, 4 m off the line): longer
  // than the straight 18 m, shorter than a detour of twice that.
  EXPECT_GT(length_m, 18.5);
  EXPECT_LT(length_m, 26.0);
  ASSERT_TRUE(first->plan.has_value());
  ASSERT_EQ(first->plan->outcome, Outcome::kSuccess) << first->plan->reason;
  EXPECT_TRUE(first->plan->verification.passed);
  EXPECT_TRUE(first->plan->verification.clearance_checked);
  EXPECT_FALSE(CupMission::InCup(first->local_target_m)) << first->local_target_m.transpose();
  const auto target = mission.planner.LocalTarget(mission.start, mission.known.ClearanceFunction(), 0.0,
                                                  std::nullopt);
  ASSERT_TRUE(target.has_value());
  EXPECT_LT((*target - first->local_target_m).norm(), 1e-9);

  bool reached = false, entered = false;
  for (double t = 0.1; t < 60.0 && !reached; t += 0.1) {
    current = StateOf(mission.planner, t);
    entered = entered || CupMission::InCup(current.position_m);
    auto step = mission.Step(t, current);
    ASSERT_TRUE(step.ok()) << step.status();
    reached = step->decision == HorizonDecision::kGoalReached;
    if (step->plan && step->plan->outcome == Outcome::kSuccess) {
      // Every trajectory it flies passed the verifier, clear by the margin.
      EXPECT_TRUE(step->plan->verification.passed) << t;
      EXPECT_GE(step->plan->verification.min_clearance_m, Options().local.safety_margin_m) << t;
    }
  }
  EXPECT_TRUE(reached) << "at " << current.position_m.transpose();
  EXPECT_FALSE(entered);
  EXPECT_EQ(mission.planner.global_plans(), 1);

  RecedingHorizonOptions kept = Options();
  kept.global_check_ahead_m = 0.0;
  CupMission straight(kept);
  State at_start;
  at_start.position_m = straight.start;
  auto into = straight.Step(0.0, at_start);
  ASSERT_TRUE(into.ok());
  EXPECT_EQ(straight.planner.global_plans(), 0);
  EXPECT_TRUE(CupMission::InCup(into->local_target_m)) << into->local_target_m.transpose();
}

// A goal walled in on every side: no way on the map as known, so the
// global path stays as it was and the step says so.
TEST(RecedingHorizonTest, AGlobalPathWithNoWayAroundIsKept) {
  OpenMission mission;
  std::vector<Point3f> shell;  // a closed box 1.6 m wide around the goal (9, 3, 2)
  for (double a = -0.8; a <= 0.8 + 1e-9; a += 0.05) {
    for (double b = -0.8; b <= 0.8 + 1e-9; b += 0.05) {
      for (const double side : {-0.8, 0.8}) {
        shell.emplace_back(static_cast<float>(9 + side), static_cast<float>(3 + a), static_cast<float>(2 + b));
        shell.emplace_back(static_cast<float>(9 + a), static_cast<float>(3 + side), static_cast<float>(2 + b));
        shell.emplace_back(static_cast<float>(9 + a), static_cast<float>(3 + b), static_cast<float>(2 + side));
      }
    }
  }
  mission.known.Add(shell);
  auto step = mission.FirstPlan();
  ASSERT_TRUE(step.ok()) << step.status();
  EXPECT_THAT(step->reason, ::testing::HasSubstr("global path blocked at (8.0"));
  EXPECT_THAT(step->reason, ::testing::HasSubstr("kept: no way to the goal"));
  EXPECT_EQ(mission.planner.global_plans(), 0);
  ASSERT_EQ(mission.planner.global_path_m().size(), 2u);
  EXPECT_EQ(mission.planner.global_path_m().back(), Vec3(9, 3, 2));
}

TEST(RecedingHorizonTest, LocalTargetMovesOffObstaclesAndBadInputIsRefused) {
  auto planner = RecedingHorizonPlanner::Create({Vec3(0, 0, 1), Vec3(10, 0, 1)}, Options());
  ASSERT_TRUE(planner.ok());
  // Free everywhere: 5 m ahead on the path.
  auto free = [](const Vec3&) { return 10.0; };
  const auto t0 = planner->LocalTarget(Vec3(1, 0.5, 1), free);
  ASSERT_TRUE(t0.has_value());
  EXPECT_LT((*t0 - Vec3(6, 0, 1)).norm(), 1e-9);
  // An obstacle ball of radius 1 around (6, 0, 1): the target moves just out of it.
  auto ball = [](const Vec3& p) { return (p - Vec3(6, 0, 1)).norm() - 1.0; };
  const auto t1 = planner->LocalTarget(Vec3(1, 0.5, 1), ball);
  ASSERT_TRUE(t1.has_value());
  EXPECT_GE(ball(*t1), Options().target_clearance_m);
  EXPECT_LE((*t1 - Vec3(6, 0, 1)).norm(), 1.0 + Options().target_clearance_m + Options().target_search_step_m + 1e-9);
  // Blocked everywhere: no target.
  EXPECT_FALSE(planner->LocalTarget(Vec3(1, 0, 1), [](const Vec3&) { return -1.0; }).has_value());
  EXPECT_FALSE(RecedingHorizonPlanner::Create({}, Options()).ok());
  RecedingHorizonOptions bad = Options();
  bad.execution_horizon_m = 6.0;  // beyond the planning horizon
  EXPECT_FALSE(RecedingHorizonPlanner::Create({Vec3::Zero(), Vec3::Ones()}, bad).ok());
  bad = Options();
  bad.global_check_ahead_m = std::nan("");
  EXPECT_FALSE(RecedingHorizonPlanner::Create({Vec3::Zero(), Vec3::Ones()}, bad).ok());
}

}  // namespace
}  // namespace aloft
