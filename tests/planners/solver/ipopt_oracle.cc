#include "ipopt_oracle.h"
#include "random_problems.h"

#include <chrono>

#include <Eigen/Dense>
#include <IpIpoptApplication.hpp>
#include <IpTNLP.hpp>

namespace aloft::solver::testing {

namespace {

using Ipopt::Index;
using Ipopt::Number;

class ConicNlp : public Ipopt::TNLP {
 public:
  explicit ConicNlp(const ConicProblem& p) : p_(p) {
    n_ = static_cast<int>(p.q.size());
    P_ = DenseP(p.P);
    A_ = Eigen::MatrixXd(p.A);
    int row = 0;
    for (const Cone& c : p.cones) {
      for (int k = 0; k < c.dim; ++k) {
        if (c.type == ConeType::kZero) linear_.push_back({row + k, 0});
        if (c.type == ConeType::kNonnegative) linear_.push_back({row + k, 1});
      }
      if (c.type == ConeType::kSecondOrder) {
        linear_.push_back({row, 1});  // s0 >= 0  <=>  A0 x <= b0
        if (c.dim > 1) socs_.push_back({row, c.dim});
      }
      row += c.dim;
    }
    m_ = static_cast<int>(linear_.size() + socs_.size());
  }

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac, Index& nnz_h, IndexStyleEnum& style) override {
    n = n_;
    m = m_;
    nnz_jac = n_ * m_;
    nnz_h = n_ * (n_ + 1) / 2;
    style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Index, Number* xl, Number* xu, Index, Number* gl, Number* gu) override {
    for (int i = 0; i < n_; ++i) {
      xl[i] = -2e19;
      xu[i] = 2e19;
    }
    int k = 0;
    for (const auto& [row, kind] : linear_) {
      gl[k] = kind == 0 ? p_.b[row] : -2e19;
      gu[k] = p_.b[row];
      ++k;
    }
    for (std::size_t c = 0; c < socs_.size(); ++c, ++k) {
      gl[k] = -2e19;
      gu[k] = 0.0;
    }
    return true;
  }

  bool get_starting_point(Index, bool, Number* x, bool, Number*, Number*, Index, bool, Number*) override {
    for (int i = 0; i < n_; ++i) x[i] = 0.0;
    return true;
  }

  bool eval_f(Index, const Number* x, bool, Number& f) override {
    const Eigen::Map<const Eigen::VectorXd> v(x, n_);
    f = 0.5 * v.dot(P_ * v) + p_.q.dot(v);
    return true;
  }

  bool eval_grad_f(Index, const Number* x, bool, Number* g) override {
    const Eigen::Map<const Eigen::VectorXd> v(x, n_);
    Eigen::Map<Eigen::VectorXd>(g, n_) = P_ * v + p_.q;
    return true;
  }

  bool eval_g(Index, const Number* x, bool, Index, Number* g) override {
    const Eigen::Map<const Eigen::VectorXd> v(x, n_);
    int k = 0;
    for (const auto& [row, kind] : linear_) g[k++] = A_.row(row).dot(v);
    for (const auto& [row, dim] : socs_) {
      const Eigen::VectorXd s = p_.b.segment(row, dim) - A_.middleRows(row, dim) * v;
      g[k++] = s.tail(dim - 1).squaredNorm() - s[0] * s[0];
    }
    return true;
  }

  bool eval_jac_g(Index, const Number* x, bool, Index, Index, Index* irow, Index* jcol, Number* values) override {
    if (values == nullptr) {
      for (int r = 0; r < m_; ++r) {
        for (int c = 0; c < n_; ++c) {
          irow[r * n_ + c] = r;
          jcol[r * n_ + c] = c;
        }
      }
      return true;
    }
    const Eigen::Map<const Eigen::VectorXd> v(x, n_);
    int k = 0;
    for (const auto& [row, kind] : linear_) {
      for (int c = 0; c < n_; ++c) values[k * n_ + c] = A_(row, c);
      ++k;
    }
    for (const auto& [row, dim] : socs_) {
      const Eigen::VectorXd s = p_.b.segment(row, dim) - A_.middleRows(row, dim) * v;
      // d/dx (|s1|^2 - s0^2) with ds/dx = -A
      const Eigen::VectorXd grad = -2.0 * A_.middleRows(row + 1, dim - 1).transpose() * s.tail(dim - 1) +
                                   2.0 * s[0] * A_.row(row).transpose();
      for (int c = 0; c < n_; ++c) values[k * n_ + c] = grad[c];
      ++k;
    }
    return true;
  }

  bool eval_h(Index, const Number*, bool, Number obj_factor, Index, const Number* lambda, bool, Index,
              Index* irow, Index* jcol, Number* values) override {
    if (values == nullptr) {
      int k = 0;
      for (int r = 0; r < n_; ++r) {
        for (int c = 0; c <= r; ++c) {
          irow[k] = r;
          jcol[k] = c;
          ++k;
        }
      }
      return true;
    }
    Eigen::MatrixXd h = obj_factor * P_;
    int k = static_cast<int>(linear_.size());
    for (const auto& [row, dim] : socs_) {
      const auto a1 = A_.middleRows(row + 1, dim - 1);
      const auto a0 = A_.row(row);
      h += lambda[k++] * (2.0 * a1.transpose() * a1 - 2.0 * a0.transpose() * a0);
    }
    int t = 0;
    for (int r = 0; r < n_; ++r) {
      for (int c = 0; c <= r; ++c) values[t++] = h(r, c);
    }
    return true;
  }

  void finalize_solution(Ipopt::SolverReturn status, Index, const Number* x, const Number*, const Number*,
                         Index, const Number*, const Number*, Number obj, const Ipopt::IpoptData*,
                         Ipopt::IpoptCalculatedQuantities*) override {
    result.converged = status == Ipopt::SUCCESS || status == Ipopt::STOP_AT_ACCEPTABLE_POINT;
    result.objective = obj;
    result.x = Eigen::Map<const Eigen::VectorXd>(x, n_);
  }

  OracleResult result;

 private:
  const ConicProblem& p_;
  int n_ = 0, m_ = 0;
  Eigen::MatrixXd P_, A_;
  std::vector<std::pair<int, int>> linear_;  // (row, 0 = equality / 1 = <=)
  std::vector<std::pair<int, int>> socs_;    // (first row, dim)
};

}  // namespace

OracleResult SolveWithIpopt(const ConicProblem& problem, double tolerance) {
  Ipopt::SmartPtr<ConicNlp> nlp = new ConicNlp(problem);
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
  app->Options()->SetNumericValue("tol", tolerance);
  app->Options()->SetIntegerValue("print_level", 0);
  app->Options()->SetStringValue("sb", "yes");
  app->Options()->SetIntegerValue("max_iter", 3000);
  app->Options()->SetStringValue("mu_strategy", "adaptive");
  if (app->Initialize() != Ipopt::Solve_Succeeded) return {};
  const auto t0 = std::chrono::steady_clock::now();
  app->OptimizeTNLP(Ipopt::SmartPtr<Ipopt::TNLP>(GetRawPtr(nlp)));
  nlp->result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return nlp->result;
}

}  // namespace aloft::solver::testing
