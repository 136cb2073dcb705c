// Gradient-based optimization of a piecewise polynomial trajectory (thesis
// ch. 3, eq. 3.2-3.12).
//
// Parametrization (eq. 3.3): the degree-7 pieces of the minimum-snap module,
// each fixed by position, velocity, acceleration and jerk at both ends
// (eta = M^-1 C d). Start and goal derivatives are fixed (d_F); a chosen
// subset of derivative orders at the interior joints is free (d_P). The
// thesis frees position, velocity and acceleration; with degree-7 pieces the
// jerk at a joint must be chosen too, and it is free here as well (all four
// orders is the default). The first stage of the two-step schedule frees
// positions only.
//
// Cost (eq. 3.2): lambda_1 f_s / s_ref + lambda_2 f_o + lambda_3 (f_v + f_a)
// - f_s: integral of the squared phi-th derivative (eq. 3.4-3.6), per piece
//   d^T M^-T Q M^-1 d. Divided by s_ref (the caller's reference, e.g. the
//   minimum over the non-position derivatives) so that the weights of
//   §3.3.1 (2.5, 1, 1) mean the same for every scale of the problem.
// - f_o: the line integral of c(d) = alpha exp(-(d - d0) / r) (eq. 3.7-3.8),
//   sum over samples of c(p(t_k)) |v(t_k)|_eps dt, d the clearance. |v| is
//   smoothed to sqrt(|v|^2 + eps^2) so that the cost is twice differentiable
//   where the vehicle is at rest. The gradient (3.9) and Hessian (3.10) are
//   those of this sum exactly, including the cross terms between position
//   and velocity across axes that (3.10) drops.
// - f_v, f_a: the same exponential shape on the limits, beta exp((u - 1) /
//   rho) with u = |v|^2 / v_max^2 (or v_mu^2 / v_max^2 per axis, as eq.
//   3.11), summed over samples times dt: a time integral, where eq. 3.11
//   weights c_v(v_mu) by |a_mu| (which vanishes, and so stops penalizing, on
//   a stretch flown at constant over-limit speed).
//
// Samples: each piece gets ceil(T / dt) samples at the midpoints of equal
// sub-intervals, weight T / n each.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "planners/common/stop_condition.h"
#include "planners/common/types.h"
#include "planners/optimize/min_snap.h"
#include "planners/optimize/obstacle_distance.h"
#include "planners/solver/newton_trust_region.h"
#include "planners/trajectory/polynomial.h"

namespace aloft {

using JointDerivatives = Eigen::Matrix<double, Eigen::Dynamic, 3>;  // as MinSnapSolution

// Bit k set: derivative k (0 position .. 3 jerk) at the interior joints is free.
inline constexpr unsigned kFreePositions = 0b0001;
inline constexpr unsigned kFreeAllDerivatives = 0b1111;

struct GradientCostOptions {
  // Weights of eq. 3.2; the thesis flew with 2.5, 1, 1 (§3.3.1).
  double smoothness_weight = 2.5;
  double collision_weight = 1.0;
  double feasibility_weight = 1.0;
  int smoothness_order = 4;              // phi: 3 jerk, 4 snap (the thesis)
  double smoothness_reference = 1.0;     // s_ref (> 0)
  // c(d) = alpha exp(-(d - d0) / r), per metre of arc (eq. 3.7).
  double collision_magnitude = 1.0;      // alpha
  double collision_threshold_m = 0.3;    // d0
  double collision_decay_m = 0.1;        // r
  // The limits' penalty beta exp((u - 1) / rho), per second.
  double feasibility_magnitude = 1.0;    // beta
  double feasibility_decay = 0.1;        // rho (u is dimensionless)
  Limits limits;
  bool per_axis_limits = false;
  double sample_interval_s = 0.05;       // dt of eq. 3.8
  double speed_epsilon_mps = 0.01;       // eps of |v|_eps
};

struct GradientCostTerms {
  double smoothness = 0.0;    // f_s / s_ref, unweighted
  double collision = 0.0;     // f_o
  double velocity = 0.0;      // f_v
  double acceleration = 0.0;  // f_a
  double total = 0.0;         // weighted sum (eq. 3.2)
  double min_sample_clearance_m = 0.0;  // over the samples
};

// The objective of eq. 3.2 over the free joint derivatives of one timing.
// Variable layout: interior joint j (1..pieces-1), free order slot s, axis a
// -> ((j - 1) * free orders + s) * 3 + a.
class GradientTrajectoryCost {
 public:
  // `joints`: (4 (pieces + 1)) x 3, all joint derivatives; the free ones are
  // the initial values of the variables, the others stay fixed.
  // `distance` may be null when collision_weight is 0; it must outlive this.
  static absl::StatusOr<GradientTrajectoryCost> Create(const JointDerivatives& joints,
                                                       const std::vector<double>& durations_s,
                                                       unsigned free_orders, const GradientCostOptions& options,
                                                       ObstacleDistance* distance);

  int num_variables() const { return num_variables_; }
  // The Hessian's half bandwidth (variables of neighbouring joints couple).
  int bandwidth() const { return 2 * 3 * free_count_ - 1; }
  std::size_t num_samples() const { return samples_.size(); }
  Eigen::VectorXd InitialVariables() const;
  JointDerivatives Joints(const Eigen::VectorXd& x) const;
  PiecewisePolynomial Trajectory(const Eigen::VectorXd& x) const;
  const std::vector<double>& durations_s() const { return durations_s_; }
  const GradientCostOptions& options() const { return options_; }

  // The cost at x; the gradient and the (exact) Hessian when not null.
  GradientCostTerms Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient = nullptr,
                             Eigen::MatrixXd* hessian = nullptr) const;

 private:
  struct Piece {
    Eigen::Matrix<double, 8, 8> smoothness;  // M^-T Q M^-1 (eq. 3.5's R, per piece)
  };
  struct Sample {
    int piece = 0;
    double weight_s = 0.0;
    // Rows of T(t)^T M^-1 for position, velocity, acceleration (eq. 3.9's F, G).
    Eigen::Matrix<double, 3, 8> basis;
  };

  GradientTrajectoryCost() = default;
  // Variable index of local derivative l (0..7) of piece i on axis a, or -1.
  int VariableIndex(int piece, int local, int axis) const;

  JointDerivatives joints_;
  std::vector<double> durations_s_;
  unsigned free_orders_ = 0;
  int free_slot_[kMinSnapJointDerivatives] = {-1, -1, -1, -1};
  int free_count_ = 0;
  int num_variables_ = 0;
  GradientCostOptions options_;
  ObstacleDistance* distance_ = nullptr;
  std::vector<Piece> pieces_;
  std::vector<Sample> samples_;
};

// The smallest f_s over the derivatives above position at the interior
// joints, positions and boundary states as in `joints` (the minimum-snap
// curve through those points in those times when phi = 4): the natural
// smoothness reference s_ref. 1 when there are no interior joints.
absl::StatusOr<double> MinimumSmoothness(const JointDerivatives& joints, const std::vector<double>& durations_s,
                                         int smoothness_order);

enum class GradientBackend {
  kNewtonTrustRegion,  // eq. 3.12, exact Hessian (the thesis' method)
  kLbfgs,              // NLopt L-BFGS, gradient only
  kMma,                // NLopt MMA, gradient only
};
const char* ToString(GradientBackend backend);

struct GradientOptimizerOptions {
  GradientCostOptions cost;
  GradientBackend backend = GradientBackend::kNewtonTrustRegion;
  // Newton steps (kNewtonTrustRegion), or cost evaluations (NLopt).
  int max_iterations = 50;
  solver::NewtonTrustRegionOptions newton;  // its max_iterations and stop are replaced
  StopCondition stop;
};

struct GradientOptimization {
  JointDerivatives joints;
  PiecewisePolynomial trajectory;
  GradientCostTerms initial;
  GradientCostTerms final;
  std::string status;
  int iterations = 0;
  int evaluations = 0;
  double seconds = 0.0;
  std::vector<solver::NewtonIteration> history;  // Newton only
};

// Minimizes eq. 3.2 over the free derivatives, from those in `joints`.
absl::StatusOr<GradientOptimization> OptimizeGradientTrajectory(const JointDerivatives& joints,
                                                                const std::vector<double>& durations_s,
                                                                unsigned free_orders,
                                                                const GradientOptimizerOptions& options,
                                                                ObstacleDistance* distance);

// Joint derivatives of the piecewise straight path through `points` (at
// least 2) with every joint at rest: each piece a rest-to-rest segment.
JointDerivatives RestToRestJoints(const std::vector<Vec3>& points);

// Duration of a rest-to-rest degree-7 segment of length L under the limits:
// the minimum-snap rest-to-rest profile peaks at 35/16 L/T in speed and
// 84 sqrt(5) / 25 L/T^2 in acceleration, so T = max(35/16 L / v_max,
// sqrt(84 sqrt(5) / 25 L / a_max)). A conservative allocation (§3.2.4).
double RestToRestDuration(double length_m, const Limits& limits);

}  // namespace aloft
