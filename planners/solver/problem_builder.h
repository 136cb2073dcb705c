// Writes conic programs the way the thesis writes them: variables, linear
// costs and quadratic terms, and constraints as affine expressions — linear
// equalities and inequalities, second-order cones and rotated second-order
// cones over lists of expressions — instead of hand-assembled matrices.
#pragma once

#include <array>
#include <initializer_list>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "planners/solver/conic_solver.h"

namespace aloft::solver {

struct Term {
  int var = 0;
  double coeff = 0.0;
};

// The terms of one expression: up to four inline, more on the heap. The
// thesis programs' rows have one to four terms and a program has thousands
// of rows: no allocation per row.
class TermList {
 public:
  TermList() = default;
  TermList(std::initializer_list<Term> terms) {
    for (const Term& t : terms) push_back(t);
  }
  void push_back(const Term& t) {
    if (size_ < kInline) {
      inline_[static_cast<std::size_t>(size_)] = t;
    } else {
      if (size_ == kInline) heap_.assign(inline_.begin(), inline_.end());
      heap_.push_back(t);
    }
    ++size_;
  }
  void clear() {
    size_ = 0;
    heap_.clear();
  }
  int size() const { return size_; }
  bool empty() const { return size_ == 0; }
  Term* begin() { return size_ > kInline ? heap_.data() : inline_.data(); }
  Term* end() { return begin() + size_; }
  const Term* begin() const { return size_ > kInline ? heap_.data() : inline_.data(); }
  const Term* end() const { return begin() + size_; }

 private:
  static constexpr int kInline = 4;
  std::array<Term, kInline> inline_{};
  std::vector<Term> heap_;
  int size_ = 0;
};

// sum_k coeff_k x_{var_k} + constant
struct Affine {
  using Term = solver::Term;
  TermList terms;
  double constant = 0.0;

  static Affine Variable(int var, double coeff = 1.0) {
    Affine e;
    e.terms.push_back({var, coeff});
    return e;
  }
  static Affine Constant(double value) {
    Affine e;
    e.constant = value;
    return e;
  }
  Affine& Add(int var, double coeff) {
    terms.push_back({var, coeff});
    return *this;
  }
  Affine& Plus(double value) {
    constant += value;
    return *this;
  }
  Affine operator-() const;
  Affine operator+(const Affine& other) const;
  Affine operator-(const Affine& other) const { return *this + (-other); }
  Affine operator*(double k) const;
  double Evaluate(const Eigen::VectorXd& x) const;
};

// A list of expressions, each moved in (a braced list would copy them).
template <typename... E>
std::vector<Affine> Exprs(E&&... e) {
  std::vector<Affine> out;
  out.reserve(sizeof...(e));
  (out.push_back(std::forward<E>(e)), ...);
  return out;
}

class ProblemBuilder {
 public:
  // Returns the index of the first new variable.
  int AddVariables(int count);
  int AddVariable() { return AddVariables(1); }
  int num_variables() const { return num_variables_; }

  // objective += value * x_i * x_j (i == j: value * x_i^2). The objective
  // must stay convex; the solver reports nonsense otherwise.
  void AddQuadraticCost(int i, int j, double value);
  void AddLinearCost(int i, double value);

  // Constraint handles index the constraints in the order added. The
  // expressions are moved in when passed as temporaries (Exprs below builds
  // a list of them without copies).
  int AddEquality(Affine e);        // e == 0
  int AddLessEqual(Affine e);       // e <= 0
  int AddGreaterEqual(const Affine& e) { return AddLessEqual(-e); }
  // ||(e[1], ..., e[k])|| <= e[0]   (k >= 0)
  int AddSecondOrderCone(std::vector<Affine> e);
  // 2 e[0] e[1] >= ||(e[2], ..., e[k])||^2, e[0] >= 0, e[1] >= 0   (k >= 1)
  int AddRotatedCone(std::vector<Affine> e);

  // INVALID_ARGUMENT for unknown variables, non-finite numbers or cones
  // with too few expressions.
  absl::StatusOr<ConicProblem> Build() const;

  // The dual variable of constraint `handle` in the constraint's own terms
  // (for a rotated cone, in the rotated coordinates; for e <= 0 it is >= 0).
  Eigen::VectorXd Dual(const ConicSolution& solution, int handle) const;
  // Signed violation of constraint `handle` at x: > 0 by how much it is
  // violated, <= 0 satisfied (then minus its slack where the constraint
  // has one: -e for e <= 0, e[0] - |e[1..]| for a second-order cone).
  double Violation(int handle, const Eigen::VectorXd& x) const;
  // Largest violation of any constraint at x (0 when feasible).
  double MaxViolation(const Eigen::VectorXd& x) const;

 private:
  enum class Kind { kEquality, kLessEqual, kSoc, kRotated };
  struct Constraint {
    Kind kind;
    std::vector<Affine> rows;
  };
  // Rows of the built problem where each constraint landed.
  struct Placement {
    int row = 0;
    int dim = 0;
  };
  std::vector<Placement> Placements() const;
  int Add(Kind kind, std::vector<Affine> rows);

  int num_variables_ = 0;
  std::vector<Eigen::Triplet<double, int>> quadratic_;
  std::vector<std::pair<int, double>> linear_;
  std::vector<Constraint> constraints_;
};

}  // namespace aloft::solver
