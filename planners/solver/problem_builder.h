// Writes conic programs the way the thesis writes them: variables, linear
// costs and quadratic terms, and constraints as affine expressions — linear
// equalities and inequalities, second-order cones and rotated second-order
// cones over lists of expressions — instead of hand-assembled matrices.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "absl/container/inlined_vector.h"
#include "absl/status/statusor.h"
#include "planners/solver/conic_solver.h"

namespace aloft::solver {

// sum_k coeff_k x_{var_k} + constant
struct Affine {
  struct Term {
    int var;
    double coeff;
  };
  // Inline up to four terms: the thesis programs' rows have one to four,
  // and a program has thousands of them (no allocation per row).
  absl::InlinedVector<Term, 4> terms;
  double constant = 0.0;

  static Affine Variable(int var, double coeff = 1.0) { return Affine{{{var, coeff}}, 0.0}; }
  static Affine Constant(double value) { return Affine{{}, value}; }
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
