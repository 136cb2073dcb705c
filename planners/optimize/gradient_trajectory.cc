#include "planners/optimize/gradient_trajectory.h"

#include <chrono>
#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "absl/strings/str_format.h"
#include "planners/solver/nlopt_minimizer.h"

namespace aloft {

namespace {

constexpr int kD = kMinSnapJointDerivatives;  // 4 derivatives per joint
constexpr int kL = 2 * kD;                     // 8 local derivatives per piece
constexpr std::size_t kMaxSamples = 200000;

double Falling(int k, int r) {
  if (r > k) return 0.0;
  double f = 1.0;
  for (int j = 0; j < r; ++j) f *= static_cast<double>(k - j);
  return f;
}

// exp(z) and its first two derivatives, continued past z = 40 by its
// second-order Taylor polynomial: C2 and finite where a wild trial step would
// overflow (e^40 ~ 2e17 already dwarfs every other term).
struct Exp2 {
  double value, first, second;
};
Exp2 CappedExp(double z) {
  constexpr double kCap = 40.0;
  if (z <= kCap) {
    const double e = std::exp(z);
    return {e, e, e};
  }
  const double e = std::exp(kCap), dz = z - kCap;
  return {e * (1.0 + dz + 0.5 * dz * dz), e * (1.0 + dz), e};
}

// Derivatives of phi with respect to (p, v, a) at one sample: the gradient
// (index order * 3 + axis) and the Hessian's non-zero 3 x 3 blocks (no
// term couples acceleration with position or velocity). Small on purpose:
// it is cleared once per sample.
struct SampleDerivatives {
  Eigen::Matrix<double, 9, 1> g = Eigen::Matrix<double, 9, 1>::Zero();
  Eigen::Matrix3d pp = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d pv = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d vv = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d aa = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d& block(int order) { return order == 1 ? vv : aa; }
};

// beta exp((u - 1) / rho) on u = |w|^2 / w_max^2 (norm) or per axis; adds to
// the value, and to the derivative blocks of `order` when wanted.
// scale beta exp((u - 1) / rho) on u = |w|^2 / w_max^2 (norm) or per axis,
// for w the derivative `order` (1 velocity, 2 acceleration); adds `weight`
// times its derivatives when d is not null. Returns the unweighted value.
double LimitPenalty(const Vec3& w, double w_max, const GradientCostOptions& o, int order, double weight_s,
                    double weight, SampleDerivatives* d) {
  const double inv2 = 1.0 / (w_max * w_max);
  const double rho = o.feasibility_decay;
  const double scale = o.feasibility_magnitude * weight_s;
  double value = 0.0;
  if (!o.per_axis_limits) {
    const Exp2 e = CappedExp((w.squaredNorm() * inv2 - 1.0) / rho);
    value = scale * e.value;
    if (d) {
      const Vec3 dz = 2.0 * inv2 / rho * w;  // d z / d w
      const double ws = weight * scale;
      d->g.segment<3>(3 * order) += ws * e.first * dz;
      d->block(order) += ws * (e.first * 2.0 * inv2 / rho * Eigen::Matrix3d::Identity() + e.second * dz * dz.transpose());
    }
  } else {
    for (int a = 0; a < 3; ++a) {
      const Exp2 e = CappedExp((w[a] * w[a] * inv2 - 1.0) / rho);
      value += scale * e.value;
      if (d) {
        const double dz = 2.0 * inv2 / rho * w[a];
        const double ws = weight * scale;
        d->g(3 * order + a) += ws * e.first * dz;
        d->block(order)(a, a) += ws * (e.first * 2.0 * inv2 / rho + e.second * dz * dz);
      }
    }
  }
  return value;
}

}  // namespace

const char* ToString(GradientBackend backend) {
  switch (backend) {
    case GradientBackend::kNewtonTrustRegion: return "newton-trust-region";
    case GradientBackend::kLbfgs: return "nlopt-lbfgs";
    case GradientBackend::kMma: return "nlopt-mma";
  }
  return "unknown";
}

absl::StatusOr<GradientTrajectoryCost> GradientTrajectoryCost::Create(const JointDerivatives& joints,
                                                                      const std::vector<double>& durations_s,
                                                                      unsigned free_orders,
                                                                      const GradientCostOptions& options,
                                                                      ObstacleDistance* distance) {
  const std::size_t pieces = durations_s.size();
  if (pieces == 0) return absl::InvalidArgumentError("gradient cost: no pieces");
  if (joints.rows() != static_cast<Eigen::Index>(kD * (pieces + 1))) {
    return absl::InvalidArgumentError(absl::StrFormat("gradient cost: %d pieces need %d joint rows, got %d", pieces,
                                                      kD * (pieces + 1), joints.rows()));
  }
  if (!joints.allFinite()) return absl::InvalidArgumentError("gradient cost: non-finite joint derivatives");
  for (const double t : durations_s) {
    if (!(t > 0.0) || !std::isfinite(t)) return absl::InvalidArgumentError("gradient cost: durations must be > 0");
  }
  if (free_orders == 0 || free_orders > kFreeAllDerivatives) {
    return absl::InvalidArgumentError("gradient cost: free_orders must name derivatives 0..3");
  }
  const GradientCostOptions& o = options;
  if (!(o.smoothness_weight >= 0.0) || !(o.collision_weight >= 0.0) || !(o.feasibility_weight >= 0.0)) {
    return absl::InvalidArgumentError("gradient cost: weights must be >= 0");
  }
  if (o.smoothness_order < 1 || o.smoothness_order > kD) {
    return absl::InvalidArgumentError("gradient cost: smoothness_order must be 1..4");
  }
  if (!(o.smoothness_reference > 0.0) || !(o.collision_decay_m > 0.0) || !(o.feasibility_decay > 0.0) ||
      !(o.sample_interval_s > 0.0) || !(o.speed_epsilon_mps > 0.0) || !std::isfinite(o.collision_threshold_m) ||
      !(o.collision_magnitude >= 0.0) || !(o.feasibility_magnitude >= 0.0)) {
    return absl::InvalidArgumentError(
        "gradient cost: smoothness_reference, decays, sample interval and eps must be > 0, magnitudes >= 0");
  }
  if (o.feasibility_weight > 0.0 && (!(o.limits.max_speed_mps > 0.0) || !(o.limits.max_acceleration_mps2 > 0.0))) {
    return absl::InvalidArgumentError("gradient cost: speed and acceleration limits must be > 0");
  }
  if (o.collision_weight > 0.0 && distance == nullptr) {
    return absl::InvalidArgumentError("gradient cost: a collision weight needs a distance source");
  }

  GradientTrajectoryCost cost;
  cost.joints_ = joints;
  cost.durations_s_ = durations_s;
  cost.free_orders_ = free_orders;
  for (int k = 0; k < kD; ++k) {
    if (free_orders & (1u << k)) cost.free_slot_[k] = cost.free_count_++;
  }
  cost.num_variables_ = static_cast<int>(pieces - 1) * cost.free_count_ * 3;
  cost.options_ = options;
  cost.distance_ = distance;

  std::size_t total_samples = 0;
  for (const double t : durations_s) {
    total_samples += static_cast<std::size_t>(std::ceil(t / o.sample_interval_s));
  }
  if (total_samples > kMaxSamples) {
    return absl::InvalidArgumentError(
        absl::StrFormat("gradient cost: %d samples (duration / sample interval) exceed %d", total_samples, kMaxSamples));
  }
  cost.pieces_.reserve(pieces);
  cost.samples_.reserve(total_samples);
  for (std::size_t i = 0; i < pieces; ++i) {
    const double t_piece = durations_s[i];
    const Eigen::Matrix<double, kL, kL> m_inv = EndpointMapping(t_piece).inverse();
    Piece piece;
    // Eq. 3.4-3.5: R = M^-T Q M^-1 for this piece's local derivatives.
    piece.smoothness = m_inv.transpose() * DerivativeCostMatrix(t_piece, o.smoothness_order) * m_inv;
    cost.pieces_.push_back(piece);
    const int n = std::max(1, static_cast<int>(std::ceil(t_piece / o.sample_interval_s)));
    const double w = t_piece / n;
    for (int k = 0; k < n; ++k) {
      const double tau = (k + 0.5) * w;
      Eigen::Matrix<double, 3, kL> monomials = Eigen::Matrix<double, 3, kL>::Zero();
      for (int r = 0; r < 3; ++r) {
        for (int j = r; j < kL; ++j) monomials(r, j) = Falling(j, r) * std::pow(tau, j - r);
      }
      Sample s;
      s.piece = static_cast<int>(i);
      s.weight_s = w;
      s.basis = monomials * m_inv;  // eq. 3.9: F = T L, G = T V_m L
      cost.samples_.push_back(s);
    }
  }
  return cost;
}

int GradientTrajectoryCost::VariableIndex(int piece, int local, int axis) const {
  const int joint = piece + local / kD;
  const int order = local % kD;
  const int last = static_cast<int>(durations_s_.size());
  if (joint == 0 || joint == last || free_slot_[order] < 0) return -1;
  return ((joint - 1) * free_count_ + free_slot_[order]) * 3 + axis;
}

Eigen::VectorXd GradientTrajectoryCost::InitialVariables() const {
  Eigen::VectorXd x(num_variables_);
  const int last = static_cast<int>(durations_s_.size());
  for (int j = 1; j < last; ++j) {
    for (int k = 0; k < kD; ++k) {
      if (free_slot_[k] < 0) continue;
      for (int a = 0; a < 3; ++a) x(((j - 1) * free_count_ + free_slot_[k]) * 3 + a) = joints_(kD * j + k, a);
    }
  }
  return x;
}

JointDerivatives GradientTrajectoryCost::Joints(const Eigen::VectorXd& x) const {
  JointDerivatives joints = joints_;
  const int last = static_cast<int>(durations_s_.size());
  for (int j = 1; j < last; ++j) {
    for (int k = 0; k < kD; ++k) {
      if (free_slot_[k] < 0) continue;
      for (int a = 0; a < 3; ++a) joints(kD * j + k, a) = x(((j - 1) * free_count_ + free_slot_[k]) * 3 + a);
    }
  }
  return joints;
}

PiecewisePolynomial GradientTrajectoryCost::Trajectory(const Eigen::VectorXd& x) const {
  return TrajectoryFromJointDerivatives(Joints(x), durations_s_);
}

GradientCostTerms GradientTrajectoryCost::Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient,
                                                   Eigen::MatrixXd* hessian) const {
  const GradientCostOptions& o = options_;
  const JointDerivatives joints = Joints(x);
  const bool derivatives = gradient != nullptr || hessian != nullptr;
  if (gradient) gradient->setZero(num_variables_);
  if (hessian) hessian->setZero(num_variables_, num_variables_);
  GradientCostTerms terms;
  terms.min_sample_clearance_m = std::numeric_limits<double>::infinity();
  const double w_s = o.smoothness_weight / o.smoothness_reference;
  const double w_o = o.collision_weight;
  const double w_f = o.feasibility_weight;

  // Local gradient (8 x 3) and Hessian (24 x 24, index axis * 8 + l) of the
  // current piece, scattered to the free variables when the piece is done.
  Eigen::Matrix<double, kL, 3> g_local;
  Eigen::Matrix<double, 3 * kL, 3 * kL> h_local;
  auto scatter = [&](int piece) {
    for (int a = 0; a < 3; ++a) {
      for (int l = 0; l < kL; ++l) {
        const int row = VariableIndex(piece, l, a);
        if (row < 0) continue;
        if (gradient) (*gradient)(row) += g_local(l, a);
        if (!hessian) continue;
        for (int b = 0; b < 3; ++b) {
          for (int m = 0; m < kL; ++m) {
            const int col = VariableIndex(piece, m, b);
            if (col >= 0) (*hessian)(row, col) += h_local(a * kL + l, b * kL + m);
          }
        }
      }
    }
  };

  std::size_t next_sample = 0;
  for (std::size_t i = 0; i < pieces_.size(); ++i) {
    Eigen::Matrix<double, kL, 3> d;
    d.topRows<kD>() = joints.middleRows<kD>(static_cast<Eigen::Index>(kD * i));
    d.bottomRows<kD>() = joints.middleRows<kD>(static_cast<Eigen::Index>(kD * (i + 1)));
    g_local.setZero();
    h_local.setZero();

    // Smoothness, eq. 3.5-3.6 per piece: d^T R d, gradient 2 R d, Hessian 2 R.
    const Eigen::Matrix<double, kL, kL>& r = pieces_[i].smoothness;
    const Eigen::Matrix<double, kL, 3> rd = r * d;
    for (int a = 0; a < 3; ++a) terms.smoothness += d.col(a).dot(rd.col(a));
    if (derivatives) {
      g_local += 2.0 * w_s * rd;
      for (int a = 0; a < 3; ++a) h_local.block<kL, kL>(a * kL, a * kL) += 2.0 * w_s * r;
    }

    for (; next_sample < samples_.size() && samples_[next_sample].piece == static_cast<int>(i); ++next_sample) {
      const Sample& s = samples_[next_sample];
      const Eigen::Matrix3d pva = s.basis * d;  // rows: p, v, a; columns: axes
      const Vec3 p = pva.row(0).transpose();
      const Vec3 v = pva.row(1).transpose();
      const Vec3 acc = pva.row(2).transpose();
      SampleDerivatives sd;

      if (w_o > 0.0) {
        // Eq. 3.8: c(d(p)) |v|_eps dt, and its exact derivatives (3.9-3.10).
        const ObstacleProbe probe = distance_->Probe(p);
        terms.min_sample_clearance_m = std::min(terms.min_sample_clearance_m, probe.clearance_m);
        if (std::isfinite(probe.clearance_m)) {
          const Exp2 e = CappedExp(-(probe.clearance_m - o.collision_threshold_m) / o.collision_decay_m);
          const double c = o.collision_magnitude * e.value;
          const double sv = std::sqrt(v.squaredNorm() + o.speed_epsilon_mps * o.speed_epsilon_mps);
          terms.collision += c * sv * s.weight_s;
          if (derivatives) {
            const double wc = w_o * s.weight_s;
            const double c1 = -o.collision_magnitude * e.first / o.collision_decay_m;  // c'(d)
            const double c2 = o.collision_magnitude * e.second / (o.collision_decay_m * o.collision_decay_m);
            const Vec3& n = probe.gradient;
            const Vec3 u = v / sv;  // d |v|_eps / d v
            sd.g.segment<3>(0) += wc * sv * c1 * n;
            sd.g.segment<3>(3) += wc * c * u;
            sd.pp += wc * sv * (c2 * n * n.transpose() + c1 * probe.hessian);
            sd.pv += wc * c1 * n * u.transpose();
            sd.vv += wc * c * (Eigen::Matrix3d::Identity() - u * u.transpose()) / sv;
          }
        }
      }
      if (w_f > 0.0) {
        // Feasibility, after eq. 3.11 (see the header for the time integral).
        SampleDerivatives* fd = derivatives ? &sd : nullptr;
        terms.velocity += LimitPenalty(v, o.limits.max_speed_mps, o, 1, s.weight_s, w_f, fd);
        terms.acceleration += LimitPenalty(acc, o.limits.max_acceleration_mps2, o, 2, s.weight_s, w_f, fd);
      }
      if (!derivatives) continue;
      // Chain rule through (p, v, a)_axis = basis.row(order) d.col(axis).
      for (int a = 0; a < 3; ++a) {
        for (int ord = 0; ord < 3; ++ord) g_local.col(a) += sd.g(3 * ord + a) * s.basis.row(ord).transpose();
      }
      if (!hessian) continue;
      // Upper blocks only (b >= a); the lower ones are mirrored per piece.
      for (int a = 0; a < 3; ++a) {
        for (int b = a; b < 3; ++b) {
          Eigen::Matrix3d w_ab;  // rows: p, v, a of axis a; columns: those of axis b
          w_ab << sd.pp(a, b), sd.pv(a, b), 0.0,  //
              sd.pv(b, a), sd.vv(a, b), 0.0,      //
              0.0, 0.0, sd.aa(a, b);
          if (w_ab.isZero(0.0)) continue;
          h_local.block<kL, kL>(a * kL, b * kL) += s.basis.transpose() * w_ab * s.basis;
        }
      }
    }
    if (hessian) {
      for (int a = 0; a < 3; ++a) {
        for (int b = a + 1; b < 3; ++b) {
          h_local.block<kL, kL>(b * kL, a * kL) = h_local.block<kL, kL>(a * kL, b * kL).transpose();
        }
      }
    }
    if (derivatives) scatter(static_cast<int>(i));
  }
  if (!std::isfinite(terms.min_sample_clearance_m)) terms.min_sample_clearance_m = 0.0;
  terms.smoothness /= o.smoothness_reference;
  terms.total = o.smoothness_weight * terms.smoothness + w_o * terms.collision +
                w_f * (terms.velocity + terms.acceleration);
  return terms;
}

absl::StatusOr<double> MinimumSmoothness(const JointDerivatives& joints, const std::vector<double>& durations_s,
                                         int smoothness_order) {
  GradientCostOptions options;
  options.smoothness_weight = 1.0;
  options.collision_weight = 0.0;
  options.feasibility_weight = 0.0;
  options.smoothness_order = smoothness_order;
  auto cost = GradientTrajectoryCost::Create(joints, durations_s, kFreeAllDerivatives & ~kFreePositions, options,
                                             nullptr);
  if (!cost.ok()) return cost.status();
  Eigen::VectorXd x = cost->InitialVariables();
  if (x.size() > 0) {
    // f_s is quadratic in the free derivatives: one Newton step is exact.
    Eigen::VectorXd g;
    Eigen::MatrixXd h;
    cost->Evaluate(x, &g, &h);
    x -= h.ldlt().solve(g);
  }
  const double value = cost->Evaluate(x).smoothness;
  return value > 0.0 && std::isfinite(value) ? value : 1.0;
}

absl::StatusOr<GradientOptimization> OptimizeGradientTrajectory(const JointDerivatives& joints,
                                                                const std::vector<double>& durations_s,
                                                                unsigned free_orders,
                                                                const GradientOptimizerOptions& options,
                                                                ObstacleDistance* distance) {
  const auto t0 = std::chrono::steady_clock::now();
  auto cost = GradientTrajectoryCost::Create(joints, durations_s, free_orders, options.cost, distance);
  if (!cost.ok()) return cost.status();
  if (options.max_iterations < 0) return absl::InvalidArgumentError("gradient: max_iterations must be >= 0");
  Eigen::VectorXd x = cost->InitialVariables();
  GradientOptimization out;
  out.initial = cost->Evaluate(x);
  if (!std::isfinite(out.initial.total)) {
    return absl::InvalidArgumentError("gradient: the initial trajectory's cost is not finite");
  }
  if (x.size() > 0 && options.max_iterations > 0) {
    if (options.backend == GradientBackend::kNewtonTrustRegion) {
      solver::NewtonTrustRegionOptions newton = options.newton;
      newton.max_iterations = options.max_iterations;
      newton.stop = options.stop;
      // Piece i couples joints i and i + 1 only: a band of two joints' variables.
      newton.bandwidth = cost->bandwidth();
      auto summary = solver::MinimizeNewtonTrustRegion(
          [&](const Eigen::VectorXd& y, Eigen::VectorXd* g, Eigen::MatrixXd* h) {
            return cost->Evaluate(y, g, h).total;
          },
          x, newton);
      if (!summary.ok()) return summary.status();
      out.status = solver::ToString(summary->status);
      out.iterations = summary->iterations;
      out.evaluations = summary->evaluations;
      out.history = std::move(summary->history);
    } else {
      solver::NloptOptions nlopt;
      nlopt.algorithm = options.backend == GradientBackend::kLbfgs ? solver::NloptOptions::Algorithm::kLbfgs
                                                                   : solver::NloptOptions::Algorithm::kMma;
      nlopt.max_evaluations = options.max_iterations;
      nlopt.stop = options.stop;
      auto summary = solver::MinimizeWithNlopt(
          [&](const Eigen::VectorXd& y, Eigen::VectorXd* g) { return cost->Evaluate(y, g, nullptr).total; }, x,
          nlopt);
      if (!summary.ok()) return summary.status();
      out.status = solver::ToString(summary->status);
      out.iterations = summary->evaluations;
      out.evaluations = summary->evaluations;
    }
  } else {
    out.status = "NOTHING_TO_DO";
  }
  out.joints = cost->Joints(x);
  out.trajectory = cost->Trajectory(x);
  out.final = cost->Evaluate(x);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

JointDerivatives RestToRestJoints(const std::vector<Vec3>& points) {
  JointDerivatives joints = JointDerivatives::Zero(static_cast<Eigen::Index>(kD * points.size()), 3);
  for (std::size_t j = 0; j < points.size(); ++j) {
    joints.row(static_cast<Eigen::Index>(kD * j)) = points[j].transpose();
  }
  return joints;
}

double RestToRestDuration(double length_m, const Limits& limits) {
  const double peak_speed = 35.0 / 16.0;                   // max s'(tau) of 35t^4 - 84t^5 + 70t^6 - 20t^7
  const double peak_acceleration = 84.0 * std::sqrt(5.0) / 25.0;  // max s''(tau), at tau = (5 - sqrt 5) / 10
  return std::max(peak_speed * length_m / limits.max_speed_mps,
                  std::sqrt(peak_acceleration * length_m / limits.max_acceleration_mps2));
}

}  // namespace aloft
