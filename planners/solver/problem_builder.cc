#include "planners/solver/problem_builder.h"

#include <cmath>

#include "absl/strings/str_format.h"

namespace aloft::solver {

Affine Affine::operator-() const { return *this * -1.0; }

Affine Affine::operator+(const Affine& other) const {
  Affine out = *this;
  for (const Term& t : other.terms) out.terms.push_back(t);
  out.constant += other.constant;
  return out;
}

Affine Affine::operator*(double k) const {
  Affine out = *this;
  for (auto& t : out.terms) t.coeff *= k;
  out.constant *= k;
  return out;
}

double Affine::Evaluate(const Eigen::VectorXd& x) const {
  double v = constant;
  for (const auto& t : terms) v += t.coeff * x[t.var];
  return v;
}

int ProblemBuilder::AddVariables(int count) {
  const int first = num_variables_;
  num_variables_ += count;
  return first;
}

void ProblemBuilder::AddQuadraticCost(int i, int j, double value) {
  // 1/2 x^T P x: value x_i x_j is P_ij = P_ji = value, or P_ii = 2 value.
  if (i == j) {
    quadratic_.emplace_back(i, i, 2.0 * value);
  } else {
    quadratic_.emplace_back(std::min(i, j), std::max(i, j), value);
  }
}

void ProblemBuilder::AddLinearCost(int i, double value) { linear_.emplace_back(i, value); }

// The expressions are taken by value and moved in: a temporary costs no
// copy (programs add thousands of them).
int ProblemBuilder::Add(Kind kind, std::vector<Affine> rows) {
  constraints_.push_back({kind, std::move(rows)});
  return static_cast<int>(constraints_.size()) - 1;
}

int ProblemBuilder::AddEquality(Affine e) { return Add(Kind::kEquality, Exprs(std::move(e))); }
int ProblemBuilder::AddLessEqual(Affine e) { return Add(Kind::kLessEqual, Exprs(std::move(e))); }
int ProblemBuilder::AddSecondOrderCone(std::vector<Affine> e) { return Add(Kind::kSoc, std::move(e)); }
int ProblemBuilder::AddRotatedCone(std::vector<Affine> e) { return Add(Kind::kRotated, std::move(e)); }

// Equalities first (one zero cone), then inequalities (one orthant), then
// each cone in order.
std::vector<ProblemBuilder::Placement> ProblemBuilder::Placements() const {
  std::vector<Placement> out(constraints_.size());
  int row = 0;
  for (Kind kind : {Kind::kEquality, Kind::kLessEqual}) {
    for (std::size_t c = 0; c < constraints_.size(); ++c) {
      if (constraints_[c].kind == kind) out[c] = {row++, 1};
    }
  }
  for (std::size_t c = 0; c < constraints_.size(); ++c) {
    const Kind kind = constraints_[c].kind;
    if (kind == Kind::kSoc || kind == Kind::kRotated) {
      out[c] = {row, static_cast<int>(constraints_[c].rows.size())};
      row += out[c].dim;
    }
  }
  return out;
}

absl::StatusOr<ConicProblem> ProblemBuilder::Build() const {
  const int n = num_variables_;
  const auto check = [n](const Affine& e, std::size_t c) -> absl::Status {
    if (!std::isfinite(e.constant)) {
      return absl::InvalidArgumentError(absl::StrFormat("constraint %d: non-finite constant", c));
    }
    for (const auto& t : e.terms) {
      if (t.var < 0 || t.var >= n) {
        return absl::InvalidArgumentError(absl::StrFormat("constraint %d: unknown variable %d", c, t.var));
      }
      if (!std::isfinite(t.coeff)) {
        return absl::InvalidArgumentError(absl::StrFormat("constraint %d: non-finite coefficient", c));
      }
    }
    return absl::OkStatus();
  };
  const std::vector<Placement> place = Placements();
  int m = 0;
  std::vector<Eigen::Triplet<double, int>> a;
  ConicProblem problem;
  problem.q = Eigen::VectorXd::Zero(n);
  for (const auto& [i, v] : linear_) {
    if (i < 0 || i >= n || !std::isfinite(v)) return absl::InvalidArgumentError("bad linear cost term");
    problem.q[i] += v;
  }
  for (const auto& t : quadratic_) {
    if (t.row() < 0 || t.col() >= n || !std::isfinite(t.value())) {
      return absl::InvalidArgumentError("bad quadratic cost term");
    }
  }
  for (const auto& p : place) m = std::max(m, p.row + p.dim);
  problem.b = Eigen::VectorXd::Zero(m);
  const double r = std::sqrt(0.5);
  for (std::size_t c = 0; c < constraints_.size(); ++c) {
    const Constraint& con = constraints_[c];
    for (const Affine& e : con.rows) {
      if (absl::Status s = check(e, c); !s.ok()) return s;
    }
    if ((con.kind == Kind::kSoc && con.rows.empty()) || (con.kind == Kind::kRotated && con.rows.size() < 2)) {
      return absl::InvalidArgumentError(absl::StrFormat("constraint %d: cone needs more expressions", c));
    }
    // s = e (cone rows) as -a x + s = const; e <= 0 as s = -e >= 0.
    const double sign = con.kind == Kind::kLessEqual ? 1.0 : -1.0;
    const auto emit = [&](std::size_t k, const Affine& e) {
      const int row = place[c].row + static_cast<int>(k);
      for (const auto& t : e.terms) a.emplace_back(row, t.var, sign * t.coeff);
      problem.b[row] = -sign * e.constant;
    };
    std::size_t first = 0;
    if (con.kind == Kind::kRotated) {
      // (u, v, w) in Q_r  <=>  ((u+v)/sqrt2, (u-v)/sqrt2, w) in Q.
      emit(0, (con.rows[0] + con.rows[1]) * r);
      emit(1, (con.rows[0] - con.rows[1]) * r);
      first = 2;
    }
    for (std::size_t k = first; k < con.rows.size(); ++k) emit(k, con.rows[k]);
  }
  problem.A.resize(m, n);
  problem.A.setFromTriplets(a.begin(), a.end());
  problem.P.resize(n, n);
  problem.P.setFromTriplets(quadratic_.begin(), quadratic_.end());
  problem.A.makeCompressed();
  problem.P.makeCompressed();
  int equalities = 0, inequalities = 0;
  for (const auto& con : constraints_) {
    equalities += con.kind == Kind::kEquality;
    inequalities += con.kind == Kind::kLessEqual;
  }
  if (equalities > 0) problem.cones.push_back({ConeType::kZero, equalities});
  if (inequalities > 0) problem.cones.push_back({ConeType::kNonnegative, inequalities});
  for (std::size_t c = 0; c < constraints_.size(); ++c) {
    if (constraints_[c].kind == Kind::kSoc || constraints_[c].kind == Kind::kRotated) {
      problem.cones.push_back({ConeType::kSecondOrder, place[c].dim});
    }
  }
  return problem;
}

Eigen::VectorXd ProblemBuilder::Dual(const ConicSolution& solution, int handle) const {
  const Placement p = Placements()[static_cast<std::size_t>(handle)];
  Eigen::VectorXd z = solution.z.segment(p.row, p.dim);
  if (constraints_[static_cast<std::size_t>(handle)].kind == Kind::kRotated) {
    const double r = std::sqrt(0.5);
    const double z0 = z[0], z1 = z[1];
    z[0] = r * (z0 + z1);
    z[1] = r * (z0 - z1);
  }
  return z;
}

double ProblemBuilder::Violation(int handle, const Eigen::VectorXd& x) const {
  const Constraint& con = constraints_[static_cast<std::size_t>(handle)];
  const auto value = [&](std::size_t k) { return con.rows[k].Evaluate(x); };
  const auto norm_from = [&](std::size_t first) {
    double w = 0.0;
    for (std::size_t k = first; k < con.rows.size(); ++k) {
      const double e = value(k);
      w += e * e;
    }
    return std::sqrt(w);
  };
  switch (con.kind) {
    case Kind::kEquality: return std::abs(value(0));
    case Kind::kLessEqual: return value(0);
    case Kind::kSoc: return norm_from(1) - value(0);
    case Kind::kRotated: {
      // Distance-like measure: violation of sqrt(2 u v) >= |w| and u, v >= 0.
      const double u = value(0), v = value(1);
      return std::max({-u, -v, norm_from(2) - std::sqrt(std::max(0.0, 2 * u * v))});
    }
  }
  return 0.0;
}

double ProblemBuilder::MaxViolation(const Eigen::VectorXd& x) const {
  double worst = 0.0;
  for (std::size_t c = 0; c < constraints_.size(); ++c) worst = std::max(worst, Violation(static_cast<int>(c), x));
  return worst;
}

}  // namespace aloft::solver
