#include "planners/optimize/bezier_corridor.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <variant>

#include <Eigen/Cholesky>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/trajectory/bernstein.h"

namespace aloft {

namespace {

using solver::Affine;

constexpr int kMinOrder = 3;
constexpr int kMaxOrder = 15;
constexpr int kMaxLimitSubdivisions = 8;

// Where each segment's control points sit among the variables: segment s
// has orders[s] + 1 points per axis, axis-major. A variable is a control
// point minus its segment's reference point (the sphere's centre, or the
// point nearest a polytope's planes): the constants of the program are then
// corridor-sized instead of map-sized (a 100 m map put 1e4 into the
// equilibrated right-hand side, and the interior-point start far off).
// Derivatives, the objective and the limits do not see the shift.
struct Layout {
  std::vector<int> orders;
  std::vector<int> offsets;
  std::vector<Vec3> references_m;
  int total = 0;
  // The limited points of a hodograph of degree d as combinations of its
  // control points: SubdivisionMatrix(d, limit_subdivisions), by d.
  std::vector<Eigen::MatrixXd> limit_weights;
  int Variable(int seg, int axis, int i) const {
    return offsets[static_cast<std::size_t>(seg)] + axis * (orders[static_cast<std::size_t>(seg)] + 1) + i;
  }
  int order(int seg) const { return orders[static_cast<std::size_t>(seg)]; }
  // Limited points of derivative l of a segment (0 when l exceeds its order).
  int LimitPointCount(int seg, int l) const {
    const int d = order(seg) - l;
    return d < 0 ? 0 : static_cast<int>(limit_weights[static_cast<std::size_t>(d)].rows());
  }
  // Control point i of a segment, one axis, in metres.
  Affine Point(int seg, int axis, int i) const {
    return Affine::Variable(Variable(seg, axis, i)).Plus(references_m[static_cast<std::size_t>(seg)][axis]);
  }
};

Vec3 ReferencePoint(const Region& region) {
  if (const auto* sphere = std::get_if<Sphere>(&region)) return sphere->center_m;
  // Least squares over the planes n_r . x = o_r (a box's centre); a
  // degenerate set of normals falls back to the origin's projection.
  const Polytope& poly = std::get<Polytope>(region);
  const Eigen::Matrix3d normal = poly.normals.transpose() * poly.normals;
  const Vec3 rhs = poly.normals.transpose() * poly.offsets_m;
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(normal);
  const Vec3 x = ldlt.solve(rhs);
  return x.allFinite() && ldlt.info() == Eigen::Success ? x : Vec3::Zero();
}

// n! / (n - l)!, exact in double for the orders used here.
double FallingFactorial(int n, int l) {
  double f = 1.0;
  for (int i = 0; i < l; ++i) f *= n - i;
  return f;
}

// Control point i of the l-th derivative's hodograph of a segment, one axis:
// n!/(n-l)! / T^l times the l-th forward difference of points i..i+l.
Affine HodographPoint(const Layout& lay, int seg, int axis, int l, int i, double T) {
  const int n = lay.order(seg);
  Affine e;
  const double scale = FallingFactorial(n, l) / std::pow(T, l);
  for (int m = 0; m <= l; ++m) {
    const double sign = ((l - m) % 2 == 0) ? 1.0 : -1.0;
    e.Add(lay.Variable(seg, axis, i + m), scale * sign * Binomial(l, m));
  }
  return e;
}

// The l-th derivative at t = (end ? T : 0) of segment `seg`, axis `axis`:
// the hodograph's first (or last) control point.
Affine EndDerivative(const Layout& lay, int seg, int axis, int l, double T, bool end) {
  const int n = lay.order(seg);
  if (l == 0) return lay.Point(seg, axis, end ? n : 0);
  return HodographPoint(lay, seg, axis, l, end ? n - l : 0, T);
}

double StateDerivative(const State& s, int l, int axis) {
  switch (l) {
    case 0: return s.position_m[axis];
    case 1: return s.velocity_mps[axis];
    case 2: return s.acceleration_mps2[axis];
    default: return s.jerk_mps3[axis];
  }
}


// The mask's entry for hodograph point i of derivative l of segment s
// (LimitMask or const LimitMask).
template <typename Mask>
auto& Held(Mask& mask, int s, int l, int i) {
  return mask[static_cast<std::size_t>(s)][static_cast<std::size_t>(l)][static_cast<std::size_t>(i)];
}

// Limited point i of derivative l of a segment, all three axes: a control
// point of one part of the subdivided hodograph (with one part, the
// hodograph's own control point i).
std::array<Affine, 3> LimitPoint(const Layout& lay, int seg, int l, int i, double T) {
  const Eigen::MatrixXd& w = lay.limit_weights[static_cast<std::size_t>(lay.order(seg) - l)];
  if (w.rows() == w.cols()) {  // one part: the weights are the identity
    return {HodographPoint(lay, seg, 0, l, i, T), HodographPoint(lay, seg, 1, l, i, T),
            HodographPoint(lay, seg, 2, l, i, T)};
  }
  std::array<Affine, 3> point;
  for (Eigen::Index k = 0; k < w.cols(); ++k) {
    const double weight = w(i, k);
    if (weight == 0.0) continue;
    for (int a = 0; a < 3; ++a) point[a] = point[a] + HodographPoint(lay, seg, a, l, static_cast<int>(k), T) * weight;
  }
  return point;
}

// Calls f(segment, l, i, limit, T) for every limited point of a limited
// derivative l (eq. 4.12: velocity, acceleration, jerk): the program's
// limit rows and the constraint generation's check walk the same points.
template <typename F>
void ForEachLimitedPoint(const BezierCorridorProblem& p, const BezierCorridorOptions& o, const Layout& lay, F&& f) {
  const double limit[4] = {0.0, o.limits.max_speed_mps, o.limits.max_acceleration_mps2, o.limits.max_jerk_mps3};
  for (int s = 0; s < static_cast<int>(p.regions.size()); ++s) {
    const double T = p.durations_s[static_cast<std::size_t>(s)];
    const int n = lay.order(s);
    for (int l = 1; l <= 3 && l <= n; ++l) {
      if (!(limit[l] > 0.0)) continue;
      for (int i = 0; i < lay.LimitPointCount(s, l); ++i) f(s, l, i, limit[l], T);
    }
  }
}

// The layout of a problem's variables, after checking the problem: INVALID_ARGUMENT
// as BuildBezierCorridorProgram documents.
absl::StatusOr<Layout> MakeLayout(const BezierCorridorProblem& p, const BezierCorridorOptions& o) {
  const int k = o.minimize_derivative;
  const int segments = static_cast<int>(p.regions.size());
  if (segments == 0) return absl::InvalidArgumentError("the corridor has no regions");
  if (!p.orders.empty() && p.orders.size() != p.regions.size()) {
    return absl::InvalidArgumentError(absl::StrFormat("%d regions but %d orders", segments, p.orders.size()));
  }
  Layout lay;
  lay.orders = p.orders.empty() ? std::vector<int>(p.regions.size(), o.order) : p.orders;
  for (const int n : lay.orders) {
    if (n < kMinOrder || n > kMaxOrder) {
      return absl::InvalidArgumentError(absl::StrFormat("order must be in [%d, %d], got %d", kMinOrder, kMaxOrder, n));
    }
    if (k < 1 || k > n) {
      return absl::InvalidArgumentError(absl::StrFormat("minimize_derivative must be in [1, %d], got %d", n, k));
    }
    lay.offsets.push_back(lay.total);
    lay.total += 3 * (n + 1);
  }
  for (const Region& region : p.regions) lay.references_m.push_back(ReferencePoint(region));
  if (o.limit_subdivisions < 1 || o.limit_subdivisions > kMaxLimitSubdivisions) {
    return absl::InvalidArgumentError(absl::StrFormat("limit_subdivisions must be in [1, %d], got %d",
                                                      kMaxLimitSubdivisions, o.limit_subdivisions));
  }
  const int highest = *std::max_element(lay.orders.begin(), lay.orders.end());
  for (int d = 0; d < highest; ++d) lay.limit_weights.push_back(SubdivisionMatrix(d, o.limit_subdivisions));
  if (p.durations_s.size() != p.regions.size()) {
    return absl::InvalidArgumentError(absl::StrFormat("%d regions but %d durations", segments, p.durations_s.size()));
  }
  for (std::size_t j = 0; j < p.durations_s.size(); ++j) {
    if (!(std::isfinite(p.durations_s[j]) && p.durations_s[j] > 0.0)) {
      return absl::InvalidArgumentError(absl::StrFormat("durations_s[%d] must be finite and > 0", j));
    }
  }
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", p.start));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal", p.goal));
  ALOFT_RETURN_IF_ERROR(ValidateLimits(o.limits));
  return lay;
}

solver::ProblemBuilder BuildProgram(const BezierCorridorProblem& p, const BezierCorridorOptions& o, const Layout& lay,
                                    const LimitMask* mask) {
  const int k = o.minimize_derivative;
  const int segments = static_cast<int>(p.regions.size());
  const int continuity_wanted = o.continuity_order < 0 ? k - 1 : o.continuity_order;
  // Boundary states up to acceleration, as far as the order allows both
  // ends of one segment to be set independently.
  const int start_boundary = std::min(2, (lay.order(0) - 1) / 2);
  const int goal_boundary = std::min(2, (lay.order(segments - 1) - 1) / 2);

  solver::ProblemBuilder b;
  b.AddVariables(lay.total);

  // Objective (eq. 4.6-4.7): int_0^T (d^k p / dt^k)^2 dt per segment and
  // axis = T^(1-2k) (n!/(n-k)!)^2 (D_k c)^T G_(n-k) (D_k c), with D_k the
  // k-th difference and G_m the Gram matrix of the degree-m Bernstein basis.
  auto base_of = [k](int n) {
    const int m = n - k;
    Eigen::MatrixXd gram(m + 1, m + 1);
    for (int i = 0; i <= m; ++i) {
      for (int j = 0; j <= m; ++j) {
        gram(i, j) = Binomial(m, i) * Binomial(m, j) / ((2 * m + 1) * Binomial(2 * m, i + j));
      }
    }
    Eigen::MatrixXd diff = Eigen::MatrixXd::Zero(m + 1, n + 1);
    for (int i = 0; i <= m; ++i) {
      for (int l = 0; l <= k; ++l) diff(i, i + l) = (((k - l) % 2 == 0) ? 1.0 : -1.0) * Binomial(k, l);
    }
    const double ff = FallingFactorial(n, k);
    return Eigen::MatrixXd(ff * ff * diff.transpose() * gram * diff);
  };
  std::vector<Eigen::MatrixXd> bases(kMaxOrder + 1);  // by order, built once each
  for (int s = 0; s < segments; ++s) {
    const int n = lay.order(s);
    if (bases[static_cast<std::size_t>(n)].size() == 0) bases[static_cast<std::size_t>(n)] = base_of(n);
    const double T = p.durations_s[static_cast<std::size_t>(s)];
    const Eigen::MatrixXd q = std::pow(T, 1 - 2 * k) * bases[static_cast<std::size_t>(n)];
    for (int a = 0; a < 3; ++a) {
      for (int i = 0; i <= n; ++i) {
        b.AddQuadraticCost(lay.Variable(s, a, i), lay.Variable(s, a, i), q(i, i));
        for (int j = i + 1; j <= n; ++j) b.AddQuadraticCost(lay.Variable(s, a, i), lay.Variable(s, a, j), 2 * q(i, j));
      }
    }
  }

  for (int a = 0; a < 3; ++a) {
    // Boundary states (eq. 4.9).
    for (int l = 0; l <= start_boundary; ++l) {
      b.AddEquality(EndDerivative(lay, 0, a, l, p.durations_s.front(), false).Plus(-StateDerivative(p.start, l, a)));
    }
    for (int l = 0; l <= goal_boundary; ++l) {
      b.AddEquality(
          EndDerivative(lay, segments - 1, a, l, p.durations_s.back(), true).Plus(-StateDerivative(p.goal, l, a)));
    }
    // Continuity at the joints (eq. 4.10), up to what both sides can carry.
    for (int s = 0; s + 1 < segments; ++s) {
      const int continuity = std::min(continuity_wanted, std::min(lay.order(s), lay.order(s + 1)) - 1);
      for (int l = 0; l <= continuity; ++l) {
        b.AddEquality(EndDerivative(lay, s, a, l, p.durations_s[static_cast<std::size_t>(s)], true) -
                      EndDerivative(lay, s + 1, a, l, p.durations_s[static_cast<std::size_t>(s + 1)], false));
      }
    }
  }

  // Safety (eq. 4.11, 5.16-5.18): every control point in its segment's region.
  for (int s = 0; s < segments; ++s) {
    const Region& region = p.regions[static_cast<std::size_t>(s)];
    const int n = lay.order(s);
    for (int i = 0; i <= n; ++i) {
      if (const auto* poly = std::get_if<Polytope>(&region)) {
        for (Eigen::Index r = 0; r < poly->normals.rows(); ++r) {
          Affine e = Affine::Constant(-poly->offsets_m(r));
          for (int a = 0; a < 3; ++a) {
            if (poly->normals(r, a) != 0.0) e = e + lay.Point(s, a, i) * poly->normals(r, a);
          }
          b.AddLessEqual(e);
        }
      } else {
        const Sphere& sphere = std::get<Sphere>(region);
        std::vector<Affine> cone = {Affine::Constant(sphere.radius_m)};
        for (int a = 0; a < 3; ++a) cone.push_back(lay.Point(s, a, i).Plus(-sphere.center_m[a]));
        b.AddSecondOrderCone(cone);
      }
    }
  }

  // Dynamics on the hodographs (eq. 4.12), per axis and/or as norms.
  ForEachLimitedPoint(p, o, lay, [&](int s, int l, int i, double limit, double T) {
    if (mask != nullptr && !Held(*mask, s, l, i)) return;
    std::vector<Affine> cone = {Affine::Constant(limit)};
    for (const Affine& ha : LimitPoint(lay, s, l, i, T)) {
      if (o.per_axis_limits) {
        b.AddLessEqual(ha + Affine::Constant(-limit));
        b.AddLessEqual(-ha + Affine::Constant(-limit));
      }
      cone.push_back(ha);
    }
    if (o.norm_limits) b.AddSecondOrderCone(cone);
  });
  return b;
}

}  // namespace

absl::StatusOr<solver::ProblemBuilder> BuildBezierCorridorProgram(const BezierCorridorProblem& p,
                                                                  const BezierCorridorOptions& o) {
  ALOFT_ASSIGN_OR_RETURN(const Layout lay, MakeLayout(p, o));
  return BuildProgram(p, o, lay, nullptr);
}

namespace {

std::vector<BezierPiece> Pieces(const BezierCorridorProblem& problem, const Layout& lay, const Eigen::VectorXd& x) {
  std::vector<BezierPiece> pieces;
  for (std::size_t s = 0; s < problem.regions.size(); ++s) {
    const int seg = static_cast<int>(s), n = lay.order(seg);
    BezierPiece piece;
    piece.duration_s = problem.durations_s[s];
    piece.control_points_m.resize(3, n + 1);
    for (int a = 0; a < 3; ++a) {
      for (int i = 0; i <= n; ++i) piece.control_points_m(a, i) = lay.Point(seg, a, i).Evaluate(x);
    }
    pieces.push_back(std::move(piece));
  }
  return pieces;
}

// Marks the hodograph control points of the solution x at or above
// `fraction` of their limit (per axis and / or as a norm, as the options
// limit them; the same expressions as BuildProgram's rows) that the mask
// does not hold yet; sets `violated` when any exceeds the limit itself
// (beyond `tolerance`, relative).
void MarkNearLimits(const BezierCorridorProblem& p, const BezierCorridorOptions& o, const Layout& lay,
                    const Eigen::VectorXd& x, double fraction, double tolerance, LimitMask* mask, bool* violated) {
  *violated = false;
  ForEachLimitedPoint(p, o, lay, [&](int s, int l, int i, double limit, double T) {
    const std::array<Affine, 3> h = LimitPoint(lay, s, l, i, T);
    const Vec3 value(h[0].Evaluate(x), h[1].Evaluate(x), h[2].Evaluate(x));
    double size = 0.0;
    if (o.per_axis_limits) size = value.cwiseAbs().maxCoeff();
    if (o.norm_limits) size = std::max(size, value.norm());
    if (size > limit * (1.0 + tolerance)) *violated = true;
    if (size >= fraction * limit) Held(*mask, s, l, i) = 1;
  });
}

// The sensitivity of the optimal value E*(T) to the durations, by the
// envelope theorem: at a primal-dual optimum (x, z) of
//   min 1/2 x'P(T)x  s.t.  A(T)x + s = b, s in K,
// dE*/dT_s = d/dT_s [1/2 x'P(T)x + z'(A(T)x - b)] at fixed (x, z), the
// Lagrangian's partial derivative (b, the boundary states and the region
// offsets, does not depend on T). Every coefficient of the program that
// depends on T_s multiplies a variable of segment s: the objective is
// block-diagonal by segment, a limit row is one segment's hodograph, and a
// continuity or boundary row is a sum of one expression per segment, each
// in its own variables and duration. So the Lagrangian is a sum of one term
// per segment, and one pair of builds at T(1 +- h), all durations moved at
// once, gives every partial: the change of x_j [1/2 (P x)_j + (A'z)_j] is
// credited to variable j's segment. Central differences with h = 1e-5: the
// coefficients are powers T^-l, so the error is ~h^2 relative.
std::vector<double> DurationGradient(const BezierCorridorProblem& p, const BezierCorridorOptions& o,
                                     const Layout& lay, const LimitMask* mask, const solver::ConicSolution& sol) {
  constexpr double kStep = 1e-5;
  BezierCorridorProblem moved = p;
  const auto build = [&](double factor) {
    for (std::size_t s = 0; s < p.durations_s.size(); ++s) moved.durations_s[s] = p.durations_s[s] * factor;
    return BuildProgram(moved, o, lay, mask).Build();
  };
  const absl::StatusOr<solver::ConicProblem> up = build(1.0 + kStep), down = build(1.0 - kStep);
  if (!up.ok() || !down.ok() || up->A.rows() != sol.z.size() || down->A.rows() != sol.z.size()) return {};
  const Eigen::VectorXd& x = sol.x;
  const solver::SparseMatrix dP = up->P - down->P;
  const solver::SparseMatrix dA = up->A - down->A;
  const Eigen::VectorXd px = dP.selfadjointView<Eigen::Upper>() * x;
  const Eigen::VectorXd az = dA.transpose() * sol.z;
  std::vector<double> g(p.durations_s.size(), 0.0);
  for (std::size_t s = 0; s < g.size(); ++s) {
    const int seg = static_cast<int>(s);
    double change = 0.0;
    const int first = lay.offsets[s], end = first + 3 * (lay.order(seg) + 1);  // the segment's variables
    for (int j = first; j < end; ++j) {
      change += x[j] * (0.5 * px[j] + az[j]);
    }
    g[s] = change / (2.0 * kStep * p.durations_s[s]);
  }
  return g;
}

BezierCorridorResult FromSolution(const solver::ConicSolution& solution) {
  BezierCorridorResult result;
  result.summary = solution.summary;
  switch (solution.summary.status) {
    case solver::ConicStatus::kSolved:
    case solver::ConicStatus::kSolvedInaccurate:
      result.status = BezierCorridorStatus::kSolved;
      break;
    case solver::ConicStatus::kPrimalInfeasible:
      result.status = BezierCorridorStatus::kInfeasible;
      result.reason =
          "no Bezier curve of this order stays in the corridor within the limits for the allocated times "
          "(the solver certified infeasibility)";
      break;
    default:
      result.status = BezierCorridorStatus::kSolverFailed;
      result.reason = absl::StrFormat("the conic solver stopped: %s", solution.summary.BriefReport());
      break;
  }
  return result;
}

}  // namespace

solver::ConicOptions CurveSolverOptions() {
  solver::ConicOptions o;
  o.eps_abs = 1e-7;
  o.eps_rel = 1e-7;
  o.refinement_steps = 3;
  o.static_regularization = 1e-9;
  return o;
}

absl::StatusOr<BezierCorridorResult> SolveBezierCorridor(const BezierCorridorProblem& problem,
                                                         const BezierCorridorOptions& options) {
  const bool limited = options.per_axis_limits || options.norm_limits;
  // Without constraint generation: one round, which holds every limit.
  const int max_rounds = options.lazy_limits && limited ? std::max(1, options.max_limit_rounds) : 1;
  // Constraint generation: the limits are mostly inactive (the allocated
  // times are seldom tight), so the program starts without them and gains
  // the hodograph points that reach or exceed kNearLimit of their limit,
  // until the solution holds every limit. A relaxation's optimum that is
  // feasible for the full program is optimal for it, so the answer is the
  // same; an infeasible relaxation proves the full program infeasible.
  // The last round holds every limit, so the rounds always end.
  constexpr double kNearLimit = 0.9;
  ALOFT_ASSIGN_OR_RETURN(const Layout lay, MakeLayout(problem, options));
  LimitMask mask(problem.regions.size());
  bool shaped = problem.held_limits.size() == problem.regions.size();
  for (std::size_t s = 0; s < problem.regions.size(); ++s) {
    for (int l = 1; l <= 3; ++l) {
      const auto points = static_cast<std::size_t>(lay.LimitPointCount(static_cast<int>(s), l));
      mask[s][static_cast<std::size_t>(l)].assign(points, 0);
      shaped = shaped && problem.held_limits[s][static_cast<std::size_t>(l)].size() == points;
    }
  }
  if (shaped) mask = problem.held_limits;  // a previous solve's rows, as the caller asks
  BezierCorridorResult result;
  int iterations = 0;
  double solve_s = 0.0, setup_s = 0.0;
  for (int round = 1;; ++round) {
    const bool last = round >= max_rounds;
    const solver::ProblemBuilder builder = BuildProgram(problem, options, lay, last ? nullptr : &mask);
    ALOFT_ASSIGN_OR_RETURN(const solver::ConicProblem program, builder.Build());
    ALOFT_ASSIGN_OR_RETURN(solver::ConicSolution solution, solver::SolveConic(program, options.solver));
    // The light regularization of CurveSolverOptions suits tight programs;
    // on a slack one it can leave the KKT system too close to singular:
    // then the round is solved again at the solver's default.
    const double default_regularization = solver::ConicOptions{}.static_regularization;
    if (solution.summary.status == solver::ConicStatus::kNumericalError &&
        options.solver.static_regularization < default_regularization) {
      solver::ConicOptions heavier = options.solver;
      heavier.static_regularization = default_regularization;
      const int first_iterations = solution.summary.iterations;
      const double first_s = solution.summary.solve_seconds;
      ALOFT_ASSIGN_OR_RETURN(solution, solver::SolveConic(program, heavier));
      solution.summary.iterations += first_iterations;
      solution.summary.solve_seconds += first_s;
    }
    iterations += solution.summary.iterations;
    solve_s += solution.summary.solve_seconds;
    setup_s += solution.summary.setup_seconds;
    result = FromSolution(solution);
    result.limit_rounds = round;
    result.summary.iterations = iterations;
    result.summary.solve_seconds = solve_s;
    result.summary.setup_seconds = setup_s;
    if (result.status != BezierCorridorStatus::kSolved) {
      result.held_limits = std::move(mask);
      return result;
    }
    bool violated = false;
    // The rows this round's program held (MarkNearLimits adds to the mask),
    // for the sensitivity, which must see the same program.
    LimitMask held;
    if (options.duration_gradient && !last) held = mask;
    // The solver meets the rows it holds to its tolerance; a point it does
    // not hold must be within the limit to the same relative tolerance.
    const double tolerance = options.solver.eps_rel + options.solver.eps_abs;
    MarkNearLimits(problem, options, lay, solution.x, kNearLimit, tolerance, &mask, &violated);
    if (last || !violated) {
      result.pieces = Pieces(problem, lay, solution.x);
      if (options.duration_gradient) {
        result.objective_gradient = DurationGradient(problem, options, lay, last ? nullptr : &held, solution);
      }
      result.objective = solution.summary.primal_objective;
      result.held_limits = std::move(mask);
      return result;
    }
  }
}

}  // namespace aloft
